"""The camera model against OpenCV and against its own inverse."""

import cv2
import numpy as np
import pytest

from detservo.errors import DetservoError
from detservo.geometry import Camera, look_at, paper_camera
from detservo.geometry.transforms import (
    invert,
    make_T,
    planar_pose,
    rot_x,
    rot_y,
    rot_z,
    transform_points,
)

# the team's later (2024+) camera: strong radial distortion, k1 k2 p1 p2 k3
LATER_DIST = (-0.503, 0.578, -0.00702, 0.00309, -0.714)


def _cv2_project(cam: Camera, P_world):
    T_cw = cam.T_camera_world
    rvec, _ = cv2.Rodrigues(T_cw[:3, :3])
    uv, _ = cv2.projectPoints(
        np.asarray(P_world, float).reshape(-1, 1, 3), rvec, T_cw[:3, 3], cam.K, np.asarray(cam.dist)
    )
    return uv.reshape(-1, 2)


@pytest.mark.parametrize("dist", [(0.0,) * 5, LATER_DIST])
def test_projection_matches_opencv(dist):
    rng = np.random.default_rng(0)
    cam = Camera(dist=dist, T_world_camera=look_at([0.2, -0.1, 0.95], [1.5, 0.3, 0.9]))
    target = np.array([1.5, 0.3, 0.9])
    P = target + rng.uniform(-0.3, 0.3, (50, 3))
    uv, z = cam.project(P)
    assert np.all(z > 0)
    np.testing.assert_allclose(uv, _cv2_project(cam, P), atol=1e-6)


@pytest.mark.parametrize("dist", [(0.0,) * 5, LATER_DIST])
def test_backprojection_inverts_projection(dist):
    rng = np.random.default_rng(1)
    cam = Camera(dist=dist, T_world_camera=look_at([0, 0, 1], [2, 0, 1]))
    # pixels in the central part, where the strong later-era distortion is invertible
    uv = np.stack([rng.uniform(120, 520, 40), rng.uniform(90, 390, 40)], axis=1)
    depth = rng.uniform(0.2, 3.0, 40)
    P = cam.backproject_world(uv, depth)
    uv2, z2 = cam.project(P)
    np.testing.assert_allclose(z2, depth, atol=1e-9)
    np.testing.assert_allclose(uv2, uv, atol=1e-4)


def test_paper_camera_defaults():
    cam = paper_camera()
    assert (cam.width, cam.height) == (640, 480)
    np.testing.assert_allclose(cam.K, [[618.43, 0, 312.16], [0, 618.43, 235.06], [0, 0, 1]])
    assert not cam.has_distortion


def test_look_at_puts_target_on_the_principal_point_with_up_up():
    eye, target = np.array([0.3, 0.2, 1.0]), np.array([1.2, -0.4, 0.9])
    cam = paper_camera(look_at(eye, target))
    ((u, v),) = cam.project([target])[0]
    assert abs(u - cam.cx) < 1e-9 and abs(v - cam.cy) < 1e-9
    ((_, v_up),) = cam.project([target + np.array([0, 0, 0.1])])[0]
    assert v_up < cam.cy  # world up is image up (smaller v)
    # a point to the left of the line of sight (seen from above) appears left in the image
    left = np.cross([0, 0, 1], target - eye)
    ((u_left, _),) = cam.project([target + 0.1 * left / np.linalg.norm(left)])[0]
    assert u_left < cam.cx


def test_camera_record_round_trip():
    cam = Camera(dist=LATER_DIST, T_world_camera=look_at([0, 0, 1], [1, 1, 1]))
    rec = cam.to_record()
    assert set(rec) == {"K", "dist", "T_world_camera"}
    back = Camera.from_record(rec, width=640, height=480)
    np.testing.assert_allclose(back.K, cam.K)
    np.testing.assert_allclose(back.T_world_camera, cam.T_world_camera)
    assert back.dist == cam.dist


def test_bad_camera_is_a_user_error():
    with pytest.raises(DetservoError, match="focal"):
        Camera(fx=0.0)
    with pytest.raises(DetservoError, match="rigid"):
        Camera(T_world_camera=np.diag([2.0, 1, 1, 1]))
    with pytest.raises(DetservoError, match="5 values"):
        Camera(dist=(0.1, 0.2))


def test_transforms_compose_and_invert():
    rng = np.random.default_rng(2)
    T_ab = make_T(rot_z(0.3) @ rot_y(-0.2) @ rot_x(1.1), (0.5, -1.0, 2.0))
    T_bc = planar_pose(1.0, 2.0, 0.7, z=0.3)
    p_c = rng.normal(size=(5, 3))
    via_b = transform_points(T_ab, transform_points(T_bc, p_c))
    np.testing.assert_allclose(via_b, transform_points(T_ab @ T_bc, p_c), atol=1e-12)
    np.testing.assert_allclose(invert(T_ab) @ T_ab, np.eye(4), atol=1e-12)
    # yaw is counter-clockwise seen from above: +x turns towards +y
    np.testing.assert_allclose(rot_z(np.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
