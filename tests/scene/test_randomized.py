"""The randomized world's renderer parts: textures, lights, spheres, distortion, photos."""

import cv2
import numpy as np
import pytest

from detservo.errors import DetservoError
from detservo.geometry.camera import Camera
from detservo.geometry.transforms import look_at, make_T
from detservo.scene import World
from detservo.scene.primitives import Box, Cylinder, Plate, Sphere
from detservo.scene.randomized import radial_distortion_ok
from detservo.scene.render import RenderSettings, render
from detservo.scene.surfaces import Surface, load_photos, value_noise

DARK = (((0.0, 0.0, 1.0), (0.0, 0.0, 0.0)),)  # one black light: colour = albedo x ambient


def _camera(eye, target, w=160, h=120, f=150.0, dist=(0.0,) * 5) -> Camera:
    return Camera(w, h, f, f, w / 2 - 0.5, h / 2 - 0.5, dist, look_at(eye, target))


def _rays_to_plane(cam: Camera, z_plane: float) -> np.ndarray:
    """World points (H, W, 3) where each pixel centre's ray meets the plane z = z_plane."""
    uu, vv = np.meshgrid(np.arange(cam.width, dtype=float), np.arange(cam.height, dtype=float))
    d_cam = np.stack([(uu - cam.cx) / cam.fx, (vv - cam.cy) / cam.fy, np.ones_like(uu)], axis=-1)
    d = d_cam @ cam.T_world_camera[:3, :3].T
    eye = cam.position
    t = (z_plane - eye[2]) / d[..., 2]
    return eye + t[..., None] * d


def test_checker_surface_on_a_plane_seen_head_on_follows_the_cells():
    c0, c1, cell = (0.91, 0.11, 0.21), (0.12, 0.33, 0.81), 0.1  # no x.5 grey levels
    world = World()
    plate = Plate(make_T(), (4.0, 4.0), (1.0, 1.0, 1.0))
    plate.surface = Surface("checker", c0, c1, scale=cell)
    world.add("floor", "floor", plate.T_world, (4.0, 4.0, 0.0), [plate])
    cam = _camera((0.013, 0.027, 1.5), (0.013, 0.027, 0.0))
    rgb = render(world, cam, RenderSettings(ambient=1.0, lights=DARK)).rgb
    X = _rays_to_plane(cam, 0.0)
    u, v = X[..., 0] / cell, X[..., 1] / cell
    odd = (np.floor(u) + np.floor(v)) % 2 == 1
    # a pixel spans 1.5 / 150 = 0.01 m: stay 0.012 m off the cell edges
    frac_u, frac_v = u % 1.0, v % 1.0
    margin = 0.012 / cell
    clear = (np.minimum(frac_u, 1 - frac_u) > margin) & (np.minimum(frac_v, 1 - frac_v) > margin)
    expect = np.where(odd[..., None], np.round(np.array(c1) * 255), np.round(np.array(c0) * 255))
    assert clear.sum() > 0.5 * clear.size
    assert np.array_equal(rgb[clear], expect[clear].astype(np.uint8))
    assert odd[clear].any() and (~odd[clear]).any()


def _face_pixel(cam: Camera, point) -> tuple[int, int]:
    R_cw = cam.T_world_camera[:3, :3].T
    rvec, _ = cv2.Rodrigues(R_cw)
    uv, _ = cv2.projectPoints(
        np.asarray(point, float).reshape(1, 1, 3),
        rvec,
        -R_cw @ cam.position,
        cam.K,
        np.asarray(cam.dist),
    )
    u, v = uv.reshape(2)
    return round(float(v)), round(float(u))


def test_a_light_from_plus_x_brightens_the_faces_whose_normal_has_plus_x():
    world = World()
    box = Box(make_T(), (0.4, 0.4, 0.4), (1.0, 1.0, 1.0))
    world.add("box", "box", box.T_world, box.size, [box])
    cam = _camera((2.0, 1.4, 1.1), (0.0, 0.0, 0.2))
    light = ((1.0, 0.0, 0.0), (0.6, 0.3, 0.0))  # reddish light along +x
    settings = RenderSettings(ambient=0.2, lights=(light,), ambient_colour=(1.0, 1.0, 0.5))
    rgb = render(world, cam, settings).rgb
    plus_x = rgb[_face_pixel(cam, (0.2, 0.0, 0.2))]
    plus_y = rgb[_face_pixel(cam, (0.0, 0.2, 0.2))]
    top = rgb[_face_pixel(cam, (0.0, 0.0, 0.4))]
    ambient = 255 * 0.2 * np.array([1.0, 1.0, 0.5])
    assert np.abs(plus_x - np.round(ambient + 255 * np.array([0.6, 0.3, 0.0]))).max() <= 1
    assert np.abs(plus_y - np.round(ambient)).max() <= 1  # n . l = 0
    assert np.abs(top - np.round(ambient)).max() <= 1


def test_sphere_outline_is_the_true_silhouette_within_a_pixel():
    world = World()
    r, centre = 0.3, np.array([0.1, -0.05, 0.3])
    sph = Sphere(make_T(t=centre - (0, 0, r)), r, (0.8, 0.5, 0.2))
    world.add("ball", "ball", sph.T_world, (2 * r,) * 3, [sph])
    cam = _camera((1.6, 0.5, 0.9), centre)
    mask = render(world, cam).instance_ids == 1
    uu, vv = np.meshgrid(np.arange(cam.width, dtype=float), np.arange(cam.height, dtype=float))
    d = np.stack([(uu - cam.cx) / cam.fx, (vv - cam.cy) / cam.fy, np.ones_like(uu)], axis=-1)
    d = d @ cam.T_world_camera[:3, :3].T
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    oc = centre - cam.position
    miss = np.linalg.norm(oc - (d @ oc)[..., None] * d, axis=-1)  # ray-centre distance
    pixel = np.linalg.norm(oc) / cam.fx  # metres per pixel at the sphere
    assert mask[miss < r - 0.7 * pixel].all()
    assert not mask[miss > r + 0.7 * pixel].any()
    assert mask.sum() > 500


def test_distortion_moves_a_point_where_opencv_projects_it_and_the_box_follows_the_mask():
    world = World()
    p = np.array([0.75, 0.5, 0.0])  # off-axis: the lens moves it by many pixels
    cube = Box(make_T(t=p - (0, 0, 0.01)), (0.02, 0.02, 0.02), (1.0, 1.0, 1.0))
    world.add("box", "cube", cube.T_world, cube.size, [cube])
    world.label_classes = ("box",)
    dist = (-0.25, 0.05, 0.0, 0.0, 0.0)
    cam = _camera((0.0, 0.0, 1.2), (0.0, 0.0, 0.0), w=200, h=160, f=140.0, dist=dist)
    result = render(world, cam)
    rows, cols = np.nonzero(result.instance_ids == 1)
    centroid = np.array([rows.mean(), cols.mean()])
    expected = np.array(_face_pixel(cam, p), float)
    pinhole = np.array(_face_pixel(cam.without_distortion(), p), float)
    assert np.linalg.norm(pinhole - expected) > 5
    assert np.linalg.norm(centroid - expected) < 1.0
    from detservo.scene.labels import compute_labels

    (label,) = compute_labels(result, world)
    assert list(label.box) == [cols.min(), rows.min(), cols.max(), rows.max()]


def test_value_noise_lies_in_unit_range_is_smooth_and_follows_its_seed():
    u = np.linspace(-3.0, 3.0, 4001)
    v = np.full_like(u, 0.37)
    a = value_noise(u, v, np.zeros(u.shape, np.int64))
    b = value_noise(u, v, np.ones(u.shape, np.int64))
    assert a.min() >= 0 and a.max() < 1 and a.std() > 0.05
    assert np.abs(np.diff(a)).max() < 0.02  # steps of 0.0015 cell: continuous
    assert np.abs(a - b).mean() > 0.05
    assert np.array_equal(a, value_noise(u, v, np.zeros(u.shape, np.int64)))


def test_photo_folder_problems_are_one_line_errors_naming_the_path(tmp_path):
    with pytest.raises(DetservoError, match=r"missing.*not found"):
        load_photos(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DetservoError, match=r"empty.*no images"):
        load_photos(tmp_path / "empty")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "broken.png").write_bytes(b"not a png")
    with pytest.raises(DetservoError, match=r"broken\.png: not a readable image"):
        load_photos(bad)
    good = tmp_path / "good"
    good.mkdir()
    img = np.zeros((30, 50, 3), np.uint8)
    img[:, :, 2] = 255  # BGR red
    cv2.imwrite(str(good / "red.png"), img)
    bank = load_photos(good, size=8)
    assert bank.shape == (1, 8, 8, 3) and (bank[0] == (255, 0, 0)).all()


def test_photo_surface_maps_the_photo_onto_the_face():
    bank = np.zeros((1, 2, 2, 3), np.uint8)
    bank[0, 0, 0] = bank[0, 1, 1] = 200  # a 2 x 2 checker photo: the same cells as a checker
    world = World()
    plate = Plate(make_T(), (4.0, 4.0), (1.0, 1.0, 1.0))
    plate.surface = Surface("photo", (0.0, 0.0, 0.0), scale=0.2)
    world.add("floor", "floor", plate.T_world, (4.0, 4.0, 0.0), [plate])
    cam = _camera((0.013, 0.027, 1.5), (0.013, 0.027, 0.0))
    rgb = render(world, cam, RenderSettings(ambient=1.0, lights=DARK, photos=bank)).rgb
    X = _rays_to_plane(cam, 0.0)
    u, v = X[..., 0] / 0.1, X[..., 1] / 0.1  # photo cells of 0.1 m
    frac_u, frac_v = u % 1.0, v % 1.0
    clear = (np.minimum(frac_u, 1 - frac_u) > 0.12) & (np.minimum(frac_v, 1 - frac_v) > 0.12)
    lit = (np.floor(u) + np.floor(v)) % 2 == 0
    assert np.array_equal(rgb[clear][:, 0] == 200, lit[clear])


def test_radial_distortion_check_refuses_lenses_that_fold_back():
    assert radial_distortion_ok(0.0, 0.0, 1.0)
    assert radial_distortion_ok(-0.2, 0.02, 0.8)
    assert not radial_distortion_ok(-0.2, 0.02, 1.0)  # the corner needs r_u > 1.6 r_d
    assert not radial_distortion_ok(-0.5, -0.2, 1.3)  # r_d peaks below the corner's radius


def test_a_coarse_lens_map_stays_within_two_hundredths_of_a_pixel_of_the_exact_one():
    from detservo.scene.render import _distortion_maps

    args = (200, 152, 130.0, 130.0, 101.3, 74.2, (-0.3, 0.08, 0.0, 0.0, 0.0))
    exact, coarse = _distortion_maps(*args), _distortion_maps(*args, 2)
    assert exact[2:] == coarse[2:]  # the same canvas
    assert np.abs(exact[0] - coarse[0]).max() < 0.02
    assert np.abs(exact[1] - coarse[1]).max() < 0.02
    assert np.abs(exact[0] - coarse[0]).max() > 0  # it is an interpolation


def test_generic_shapes_rest_on_the_floor_or_a_table_top_away_from_camera_and_machines():
    from detservo.scene.layout import load_layout
    from detservo.scene.primitives import primitive_points
    from detservo.scene.randomized import (
        GENERIC_CLASSES,
        CameraRandomization,
        RandomizeConfig,
        ShapesConfig,
        sample_randomized_scene,
    )
    from detservo.scene.sampling import SceneConfig, ViewConfig, _inside_machine

    cfg = RandomizeConfig(
        camera=CameraRandomization(frames=((160, 120),)),
        shapes=ShapesConfig(count=(6, 10), on_table_probability=0.6),
    )
    layouts = [load_layout("grasping-challenge")]
    n_shapes, on_tables = 0, 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        scene = sample_randomized_scene(rng, layouts, SceneConfig(), ViewConfig(), cfg)
        world = scene.world
        tops = [o.size[2] for o in world.objects.values() if "table" in o.name]
        machines = [o.T_world_object for o in world.of_kind("machine")]
        eye = scene.camera.position
        for obj in world.objects.values():
            if obj.kind not in GENERIC_CLASSES:
                continue
            n_shapes += 1
            pts = np.concatenate([primitive_points(p) for p in obj.primitives])
            bottom = pts[:, 2].min()
            assert min(abs(bottom - z) for z in [0.0, *tops]) < 1e-9, (obj.name, bottom)
            on_tables += bottom > 0
            centre = pts[:, :2].mean(axis=0)
            assert np.hypot(*(centre - eye[:2])) > 0.3
            assert not _inside_machine(centre, machines, 0.0)
    assert n_shapes >= 20 and on_tables >= 1


def test_a_lit_sphere_is_shaded_with_the_true_normal_at_each_pixel():
    world = World()
    r, centre = 0.3, np.array([0.0, 0.0, 0.3])
    sph = Sphere(make_T(), r, (1.0, 1.0, 1.0))
    world.add("ball", "ball", sph.T_world, (2 * r,) * 3, [sph])
    cam = _camera((1.5, -0.4, 0.8), centre)
    light = np.array([0.3, -0.8, 0.5])
    settings = RenderSettings(ambient=0.0, lights=((tuple(light), (1.0, 1.0, 1.0)),))
    result = render(world, cam, settings)
    inner = cv2.erode((result.instance_ids == 1).astype(np.uint8), np.ones((3, 3))) > 0
    vv, uu = np.nonzero(inner)
    d = np.stack([(uu - cam.cx) / cam.fx, (vv - cam.cy) / cam.fy, np.ones(len(uu))], axis=1)
    d = d @ cam.T_world_camera[:3, :3].T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    oc = cam.position - centre
    bq = d @ oc
    t = -bq - np.sqrt(bq**2 - (oc @ oc - r * r))  # first ray-sphere hit
    n = (cam.position + t[:, None] * d - centre) / r
    expect = 255 * np.maximum(0.0, n @ (light / np.linalg.norm(light)))
    got = result.rgb[vv, uu, 0].astype(float)
    assert len(got) > 500
    assert np.abs(got - expect).max() <= 1.0  # rounding only
    assert got.std() > 30  # a gradient across the ball, not flat facets


def test_a_lit_cylinder_mantle_is_shaded_with_the_true_normal_at_each_pixel():
    world = World()
    r, h = 0.25, 1.0
    cyl = Cylinder(make_T(), r, h, (1.0, 1.0, 1.0), segments=24)
    world.add("cylinder", "cylinder", cyl.T_world, (2 * r, 2 * r, h), [cyl])
    cam = _camera((1.4, 0.5, 0.5), (0.0, 0.0, 0.5))  # level with the mantle: no cap in view
    light = np.array([0.2, 0.9, 0.3])
    settings = RenderSettings(ambient=0.1, lights=((tuple(light), (0.9, 0.9, 0.9)),))
    result = render(world, cam, settings)
    inner = cv2.erode((result.instance_ids == 1).astype(np.uint8), np.ones((3, 3))) > 0
    vv, uu = np.nonzero(inner)
    d = np.stack([(uu - cam.cx) / cam.fx, (vv - cam.cy) / cam.fy, np.ones(len(uu))], axis=1)
    d = d @ cam.T_world_camera[:3, :3].T
    o = cam.position
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    bq = o[0] * d[:, 0] + o[1] * d[:, 1]
    t = (-bq - np.sqrt(bq**2 - a * (o[0] ** 2 + o[1] ** 2 - r * r))) / a
    hit = o + t[:, None] * d
    n = np.stack([hit[:, 0], hit[:, 1], np.zeros(len(t))], axis=1) / r
    expect = 255 * (0.1 + 0.9 * np.maximum(0.0, n @ (light / np.linalg.norm(light))))
    got = result.rgb[vv, uu, 0].astype(float)
    assert len(got) > 500
    assert np.abs(got - expect).max() <= 1.0
