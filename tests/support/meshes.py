"""Small exact meshes for tests: axis-aligned boxes, and a shape-basis file made of them."""
from pathlib import Path
from typing import Sequence

import numpy as np

#: The 12 triangles of a box over the corners ``(+-x, +-y, +-z)`` numbered ``4 x + 2 y + z``
#: (bit set = positive side), outward winding.
BOX_FACES = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])


def box_vertices(half_extents: Sequence[float], centre: Sequence[float] = (0, 0, 0)) -> np.ndarray:
    """``(8, 3)`` corners of the box ``centre +- half_extents`` (order of :data:`BOX_FACES`)."""
    signs = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)]) * 2 - 1
    return np.asarray(centre, dtype=np.float64) + signs * np.asarray(half_extents, np.float64)


def write_box_shape_basis(path: Path, half_extents: Sequence[Sequence[float]],
                          car_ids: Sequence[int]) -> Path:
    """A shape-basis ``.npz`` (the converter's keys) whose models are boxes, one per car id."""
    models = np.stack([box_vertices(h) for h in half_extents])
    np.savez(path, template=models.mean(0), basis=models - models.mean(0),
             faces=BOX_FACES, model_vertices=models, car_ids=np.asarray(car_ids))
    return path
