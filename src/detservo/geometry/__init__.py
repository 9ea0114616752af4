"""detservo.geometry: camera model, frames and poses (numpy and OpenCV only).

- :mod:`detservo.geometry.transforms`: SE(3) helpers on 4x4 matrices.
- :mod:`detservo.geometry.camera`: :class:`Camera` (intrinsics, distortion, pose,
  projection, back-projection); :func:`paper_camera`, the default.
- :mod:`detservo.geometry.triangulate`: object position from a box and known size.
- :mod:`detservo.geometry.planar`: SE(2) helpers on (x, y, yaw) poses.
"""

from detservo.geometry.camera import Camera, paper_camera
from detservo.geometry.transforms import invert, look_at, make_T, planar_pose, transform_points
from detservo.geometry.triangulate import triangulate

__all__ = [
    "Camera",
    "invert",
    "look_at",
    "make_T",
    "paper_camera",
    "planar_pose",
    "transform_points",
    "triangulate",
]
