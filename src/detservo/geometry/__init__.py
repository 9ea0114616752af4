"""detservo.geometry: camera model, frames and poses (numpy and OpenCV only).

- :mod:`detservo.geometry.transforms`: SE(3) helpers on 4x4 matrices.
- :mod:`detservo.geometry.camera`: :class:`Camera` (intrinsics, distortion, pose,
  projection, back-projection); :func:`paper_camera`, the default.
"""

from detservo.geometry.camera import Camera, paper_camera
from detservo.geometry.transforms import invert, look_at, make_T, planar_pose, transform_points

__all__ = [
    "Camera",
    "invert",
    "look_at",
    "make_T",
    "paper_camera",
    "planar_pose",
    "transform_points",
]
