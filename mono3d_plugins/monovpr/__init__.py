"""MonoVPR (Li et al.): monocular vehicle pose and shape by HDCA and BIMR, on ApolloCar3D.

Modules (registered on import, MODELS): :class:`MonoVPR` detector (a Mask R-CNN),
:class:`MonoVPRRoIHead` (mmdet's StandardRoIHead plus the 3D branches), :class:`HDCAHead`
(hierarchical dual-context attention, translation), :class:`BIMRHead` (bounded iterative mesh
refiner, shape). The losses (:mod:`.losses`) and the distance-based 3D NMS (:mod:`.nms3d`) are
functions; rotations come from :mod:`mono3d_plugins.geometry.rotations`.
"""
from .bimr_head import BIMRHead
from .hdca_head import HDCAHead
from .monovpr_detector import MonoVPR
from .monovpr_roi_head import MonoVPRRoIHead

__all__ = ['BIMRHead', 'HDCAHead', 'MonoVPR', 'MonoVPRRoIHead']
