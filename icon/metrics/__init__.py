"""The paper's reconstruction metrics; each module documents its protocol.

- :mod:`icon.metrics.surface`: Chamfer (bi-directional point-to-surface) and P2S, in cm.
- :mod:`icon.metrics.normals`: L2 error between normal images rendered from 4 views.
- :mod:`icon.metrics.align`: similarity / ICP alignment when the camera is unknown.
"""

from icon.metrics.align import SimilarityTransform, icp_align, similarity_align
from icon.metrics.normals import NormalMetrics, normal_error, normal_metrics
from icon.metrics.surface import (
    SurfaceMetrics,
    chamfer_cm,
    p2s_cm,
    point_to_surface,
    sample_surface,
    surface_metrics,
)

__all__ = [
    "NormalMetrics",
    "SimilarityTransform",
    "SurfaceMetrics",
    "chamfer_cm",
    "icp_align",
    "normal_error",
    "normal_metrics",
    "p2s_cm",
    "point_to_surface",
    "sample_surface",
    "similarity_align",
    "surface_metrics",
]
