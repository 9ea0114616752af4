"""Renderer and labels against independent geometry: boxes, occlusion, depth, determinism."""

import numpy as np
import pytest

from detservo.geometry import Camera, look_at, paper_camera
from detservo.geometry.transforms import make_T
from detservo.scene.labels import compute_labels
from detservo.scene.primitives import Box
from detservo.scene.render import RenderSettings, render
from detservo.scene.world import LABEL_CLASSES, World, add_field, add_machine, add_workpiece

from .helpers import projected_box, ray_cylinder_depth, surface_points


def _random_view(rng, target, dist_range=(0.15, 1.5)):
    d = float(np.exp(rng.uniform(*np.log(dist_range))))
    bearing = rng.uniform(-0.8, 0.8)
    eye = target + d * np.array([np.cos(bearing), np.sin(bearing), 0.0])
    eye[2] = target[2] + rng.uniform(-0.05, 0.15)
    aim = target + rng.uniform(-0.3, 0.3, 3) * d * np.array([0.3, 0.3, 0.2])
    return paper_camera(look_at(eye, aim))


def _label_world(kind_filter=None):
    """An RS machine's labelled parts (belt ends, slide) alone, plus a workpiece on its own."""
    full = World()
    add_machine(full, "M", "RS", 0.0, 0.0, 0.4)
    world = World()
    for obj in full.objects.values():
        if obj.kind in ("conveyor", "slide"):
            world.add(obj.kind, obj.name, obj.T_world_object, obj.size, obj.primitives, obj.facing)
    return world


def test_box_matches_projected_surface_points_for_unoccluded_objects():
    rng = np.random.default_rng(0)
    checked = {k: 0 for k in LABEL_CLASSES}
    for trial in range(60):
        if trial % 2 == 0:
            world = World()
            T = make_T(t=(rng.uniform(-1, 1), rng.uniform(-1, 1), 0.9))
            add_workpiece(
                world,
                T,
                "red",
                ("blue",) * int(rng.integers(0, 4)),
                "black" if rng.random() < 0.5 else None,
            )
            target = T[:3, 3] + [0, 0, 0.02]
        else:
            world = _label_world()
            obj = world.of_kind("conveyor" if rng.random() < 0.5 else "slide")[0]
            target = obj.T_world_object[:3, 3] + obj.facing * 0.0
            target = target.copy()
        if trial % 2 == 1:  # look from the face's side
            face = obj.facing
            d = float(np.exp(rng.uniform(np.log(0.15), np.log(1.5))))
            b = rng.uniform(-0.7, 0.7)
            c, s = np.cos(b), np.sin(b)
            dirn = np.array([c * face[0] - s * face[1], s * face[0] + c * face[1], 0.0])
            eye = target + d * dirn + [0, 0, rng.uniform(-0.02, 0.12)]
            cam = paper_camera(look_at(eye, target + rng.uniform(-0.05, 0.05, 3) * d))
        else:
            cam = _random_view(rng, target)
        result = render(world, cam)
        labels = compute_labels(result, world)
        for lab in labels:
            if lab.truncated:
                continue
            kind = LABEL_CLASSES[lab.class_id]
            want = projected_box(cam.to_record(), surface_points(lab.object.to_record(), kind))
            assert np.abs(lab.box - want).max() <= 1.0, (kind, lab.box, want)
            assert lab.visibility > 0.97
            checked[kind] += 1
    assert all(v >= 5 for v in checked.values()), checked


def test_box_with_lens_distortion_matches_opencv_projection():
    dist = (-0.503, 0.578, -0.00702, 0.00309, -0.714)
    rng = np.random.default_rng(5)
    n = 0
    for _ in range(12):
        world = World()
        T = make_T(t=(0.0, 0.0, 0.9))
        add_workpiece(world, T, "silver", (), "grey")
        eye = np.array([rng.uniform(0.25, 0.8), rng.uniform(-0.2, 0.2), 0.95])
        cam = Camera(dist=dist, T_world_camera=look_at(eye, T[:3, 3] + rng.uniform(-0.04, 0.04, 3)))
        labels = compute_labels(render(world, cam), world)
        assert len(labels) == 1
        lab = labels[0]
        if lab.truncated:
            continue
        want = projected_box(cam.to_record(), surface_points(lab.object.to_record(), "workpiece"))
        # 1 px as without distortion, plus up to 0.5 px from the nearest-neighbour remap
        assert np.abs(lab.box - want).max() <= 1.5, (lab.box, want)
        n += 1
    assert n >= 6


def test_object_fully_behind_a_machine_gets_no_label_and_no_pixels():
    world = World()
    add_field(world, (-3, 3), (-3, 3))
    add_machine(world, "M", "CS", 1.0, 0.0, 0.0)
    wp = add_workpiece(world, make_T(t=(1.6, 0.0, 0.0)), "red")  # on the floor behind the machine
    cam = paper_camera(look_at([0.0, 0.0, 0.5], [1.6, 0.0, 0.0125]))
    result = render(world, cam)
    assert not np.any(result.instance_ids == wp.instance)
    assert all(lab.instance != wp.instance for lab in compute_labels(result, world))
    # the same view without the machine sees it
    bare = World()
    wp2 = add_workpiece(bare, make_T(t=(1.6, 0.0, 0.0)), "red")
    assert [lab.instance for lab in compute_labels(render(bare, cam), bare)] == [wp2.instance]


@pytest.mark.parametrize("distance", [0.3, 0.8])
def test_half_hidden_workpiece_has_visibility_near_one_half(distance):
    world = World()
    wp = add_workpiece(world, make_T(t=(distance, 0.0, 0.9)), "red", ("green",), "black")
    centre = np.array([distance, 0.0, 0.9 + wp.size[2] / 2])
    eye = np.array([0.0, 0.0, centre[2]])
    # a box whose edge (y = 0) lies on the line of sight through the workpiece axis
    world.add(
        "distractor",
        "wall",
        make_T(t=(distance / 2, -0.1, 0.8)),
        (0.01, 0.2, 0.3),
        [Box(make_T(t=(distance / 2, -0.1, 0.8)), (0.01, 0.2, 0.3), (0.5, 0.5, 0.5))],
    )
    cam = paper_camera(look_at(eye, centre))
    result = render(world, cam)
    labels = compute_labels(result, world)
    assert len(labels) == 1
    assert labels[0].visibility == pytest.approx(0.5, abs=0.05)
    # under a visibility threshold the label goes, the pixels stay
    assert compute_labels(result, world, min_visibility=0.6) == []
    assert np.any(result.instance_ids == wp.instance)


def test_depth_at_workpiece_centre_equals_surface_z():
    rng = np.random.default_rng(3)
    for _ in range(20):
        world = World()
        add_field(world, (-3, 3), (-3, 3))
        T = make_T(t=(rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 0.9))
        wp = add_workpiece(world, T, "black", ("yellow",) * int(rng.integers(0, 3)))
        centre = T[:3, 3] + [0, 0, wp.size[2] / 2]
        cam = _random_view(rng, centre)
        result = render(world, cam)
        ((u, v),) = cam.project([centre])[0]
        ui, vi = int(np.rint(u)), int(np.rint(v))
        if not (0 <= ui < 640 and 0 <= vi < 480):
            continue
        want = ray_cylinder_depth(cam.to_record(), ui, vi, wp.to_record())
        assert np.isfinite(want)
        assert result.instance_ids[vi, ui] == wp.instance
        assert abs(float(result.depth[vi, ui]) - want) < 0.002


def test_conveyor_label_only_for_the_end_facing_the_camera():
    world = World()
    add_machine(world, "M", "BS", 0.0, 0.0, 0.0)
    cam = paper_camera(look_at([0.6, 0.25, 1.05], [0.16, 0.0, 0.89]))  # on the input side
    labels = compute_labels(render(world, cam), world)
    names = [lab.object.name for lab in labels if LABEL_CLASSES[lab.class_id] == "conveyor"]
    assert names == ["M:input"]


def test_render_is_deterministic_and_shapes_are_right():
    world = World()
    add_field(world, (-3, 3), (-3, 3))
    add_machine(world, "M", "RS", 0.0, 0.0, 0.0)
    bg = np.random.default_rng(0).integers(0, 255, (480, 640, 3)).astype(np.uint8)
    cam = paper_camera(look_at([0.8, 0.1, 1.0], [0.17, -0.2, 0.9]))
    a = render(world, cam, RenderSettings(background=bg))
    b = render(world, cam, RenderSettings(background=bg))
    assert a.rgb.shape == (480, 640, 3) and a.rgb.dtype == np.uint8
    assert a.depth.dtype == np.float32 and a.instance_ids.dtype == np.int32
    for x, y in ((a.rgb, b.rgb), (a.depth, b.depth), (a.instance_ids, b.instance_ids)):
        assert np.array_equal(x, y)
    # background pixels show the background image, and only there is depth 0
    empty = a.instance_ids == 0
    assert empty.any()
    assert np.array_equal(a.rgb[empty], bg[empty])
    assert np.all(a.depth[empty] == 0) and np.all(a.depth[~empty] > 0)


def test_moving_an_object_moves_its_pixels_and_label():
    world = World()
    wp = add_workpiece(world, make_T(t=(0.5, 0.0, 0.9)), "red", ("orange",))
    cam = paper_camera(look_at([0.0, 0.0, 0.95], [0.5, 0.0, 0.91]))
    before = compute_labels(render(world, cam), world)[0].box
    world.move(wp.instance, make_T(t=(0.5, 0.06, 0.9)))
    after = compute_labels(render(world, cam), world)[0]
    want = projected_box(cam.to_record(), surface_points(wp.to_record(), "workpiece"))
    assert np.abs(after.box - want).max() <= 1.0
    assert after.box[0] < before[0] - 50  # +y is to the camera's left


def test_slide_end_stop_stands_out_from_the_slide_floor():
    """The labelled end of the slide must differ in the image from the floor behind it
    (else the box's inner edge is invisible); measured on the rendered pixels of each."""
    rng = np.random.default_rng(11)
    for _ in range(5):
        world = World()
        add_machine(world, "M", "RS", 0.0, 0.0, 0.0, rng=rng)
        end = world.of_kind("slide")[0]
        body = world.of_kind("slide-body")[0]
        target = end.T_world_object[:3, 3]
        eye = target + end.facing * rng.uniform(0.3, 0.8) + [0, 0, rng.uniform(0.1, 0.3)]
        result = render(world, paper_camera(look_at(eye, target)))
        grey = result.rgb.astype(float).mean(axis=2)
        on_end = grey[result.instance_ids == end.instance]
        on_body = grey[result.instance_ids == body.instance]
        assert on_end.size > 50 and on_body.size > 50
        assert np.median(on_end) < 0.5 * np.median(on_body), (np.median(on_end), np.median(on_body))
