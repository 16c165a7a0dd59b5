"""A linear Kalman filter over a batch of independent tracks (numpy, float64).

Every track shares one linear-Gaussian model: state transition ``F`` (D x D), measurement
matrix ``H`` (M x D, here a selection of the first M state entries), process noise ``Q``,
measurement noise ``R`` and initial covariance ``P0``. The filter keeps the states of all live
tracks stacked, ``x`` (N, D) and ``P`` (N, D, D), so one frame costs a handful of batched numpy
calls however many tracks there are (SORT's per-track filter objects cost a python call per
track).

Equations (per track; the same as ``filterpy.kalman.KalmanFilter``, which the tests check):

- predict: ``x <- F x``, ``P <- F P F^T + Q``;
- update with measurement ``z`` (M,): ``y = z - H x``, ``S = H P H^T + R``,
  ``K = P H^T S^-1``, ``x <- x + K y`` and the Joseph form
  ``P <- (I - K H) P (I - K H)^T + K R K^T``;
- a diagonal ``S`` (SORT's model, whose coordinates never couple, keeps its off-diagonal
  entries exactly 0) is inverted entry by entry, which is what LAPACK returns for it too: the
  LAPACK call alone can cost more than the rest of a frame on a busy multi-threaded BLAS;
- a new track starts at ``x = [z, 0]`` (unobserved entries zero) with ``P = P0``;
- a rigid change of coordinates ``x <- A x + b`` (ego-motion compensation) maps the covariance
  to ``A P A^T``.
"""
from typing import Optional

import numpy as np

__all__ = ['BatchedKalmanFilter']


class BatchedKalmanFilter:
    """Stacked states of N tracks under one linear model (see the module docstring).

    Args:
        transition: ``F``, (D, D).
        dim_measurement: ``M``: measurements observe the first M state entries (``H = [I 0]``).
        process_noise: ``Q``, (D, D).
        measurement_noise: ``R``, (M, M).
        initial_covariance: ``P0``, (D, D), the covariance of a new track.

    Attributes:
        x: (N, D) states; ``P``: (N, D, D) covariances.
    """

    def __init__(self, transition: np.ndarray, dim_measurement: int, process_noise: np.ndarray,
                 measurement_noise: np.ndarray, initial_covariance: np.ndarray) -> None:
        self.F = np.asarray(transition, dtype=np.float64)
        dim = self.F.shape[0]
        if self.F.shape != (dim, dim) or not 0 < dim_measurement <= dim:
            raise ValueError(f'BatchedKalmanFilter: transition must be square (got '
                             f'{self.F.shape}) and 0 < dim_measurement <= {dim}')
        self.dim_x, self.dim_z = dim, int(dim_measurement)
        self.Q = np.asarray(process_noise, dtype=np.float64).reshape(dim, dim)
        self.R = np.asarray(measurement_noise, dtype=np.float64).reshape(self.dim_z, self.dim_z)
        self.P0 = np.asarray(initial_covariance, dtype=np.float64).reshape(dim, dim)
        self._eye = np.eye(dim)
        self.x = np.zeros((0, dim))
        self.P = np.zeros((0, dim, dim))

    def __len__(self) -> int:
        return self.x.shape[0]

    def predict(self) -> None:
        """``x <- F x``, ``P <- F P F^T + Q`` for every track."""
        self.x = self.x @ self.F.T
        self.P = self.F @ self.P @ self.F.T + self.Q

    def update(self, rows: np.ndarray, z: np.ndarray) -> None:
        """Correct tracks ``rows`` (K,) with measurements ``z`` (K, M) (Joseph form)."""
        if len(rows) == 0:
            return
        x, P = self.x[rows], self.P[rows]
        residual = z - x[:, :self.dim_z]
        PHt = P[:, :, :self.dim_z]                                  # P H^T, (K, D, M)
        S = PHt[:, :self.dim_z, :] + self.R                         # H P H^T + R
        diagonal = np.einsum('kii->ki', S)
        if np.count_nonzero(S) == np.count_nonzero(diagonal):      # S diagonal: 1 / S_ii
            gain = PHt / diagonal[:, None, :]                       # K, (K, D, M)
        else:
            gain = PHt @ np.linalg.inv(S)
        self.x[rows] = x + (gain @ residual[:, :, None])[:, :, 0]
        I_KH = np.broadcast_to(self._eye, P.shape).copy()
        I_KH[:, :, :self.dim_z] -= gain                             # I - K H
        self.P[rows] = (I_KH @ P @ I_KH.transpose(0, 2, 1)
                        + gain @ self.R @ gain.transpose(0, 2, 1))

    def append(self, z: np.ndarray) -> None:
        """Start one track per row of ``z`` (K, M): ``x = [z, 0]``, ``P = P0``."""
        new = np.zeros((len(z), self.dim_x))
        new[:, :self.dim_z] = z
        self.x = np.concatenate([self.x, new])
        self.P = np.concatenate([self.P, np.broadcast_to(self.P0, (len(z),) + self.P0.shape)])

    def keep(self, mask: np.ndarray) -> None:
        """Drop the tracks where ``mask`` (N,) is False."""
        self.x, self.P = self.x[mask], self.P[mask]

    def transform(self, linear: np.ndarray, offset: Optional[np.ndarray] = None) -> None:
        """Change coordinates of every track: ``x <- A x + b``, ``P <- A P A^T``."""
        linear = np.asarray(linear, dtype=np.float64)
        self.x = self.x @ linear.T
        if offset is not None:
            self.x = self.x + offset
        self.P = linear @ self.P @ linear.T
