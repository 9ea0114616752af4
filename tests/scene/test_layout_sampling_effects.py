"""Layouts against the paper's machine poses, the view sampler's ranges, the image effects' maths."""

import numpy as np
import pytest

from detservo.errors import ConfigError
from detservo.geometry import paper_camera
from detservo.scene.effects import (
    EffectsConfig,
    apply_effects,
    exposure_white_balance,
    gaussian_blur,
    jpeg_roundtrip,
    sensor_noise,
)
from detservo.scene.layout import build_world, load_layout
from detservo.scene.render import render
from detservo.scene.sampling import SceneConfig, ViewConfig, _level, relative_yaw, sample_scene
from detservo.scene.world import BELT_TOP, machine_input_point


def test_shipped_layouts_hold_the_reference_poses():
    paper = load_layout("paper-evaluation")
    got = {m.name: (m.type, m.x, m.y, m.yaw) for m in paper.machines}
    assert got == {
        "C-BS": ("BS", -1.5, 1.475, 0.0),
        "C-CS1": ("CS", -2.518, 3.518, -2.356),
        "C-RS1": ("RS", -4.525, 2.5, -1.5708),
    }
    gc = load_layout("grasping-challenge")
    assert gc.machine("C-RS1").yaw == pytest.approx(np.pi, abs=1e-4)
    world, poses = build_world(gc)
    # the input point lies 0.175 m along the machine's +x from its centre, at belt height
    p = machine_input_point(poses["C-BS"], "input")
    # (the file gives yaw 1.5708 for pi/2: 4e-6 rad x 0.175 m is under 1e-6 m)
    np.testing.assert_allclose(p, [-0.475, 1.5 + 0.175, BELT_TOP], atol=1e-6)
    kinds = [o.kind for o in world.objects.values()]
    assert kinds.count("conveyor") == 6 and kinds.count("slide") == 1 and kinds.count("shelf") == 1


def test_layout_with_a_misspelt_key_is_refused(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "name: x\nfield: {x: [0, 1], y: [0, 1]}\nmachines:\n  - {name: A, type: BS, x: 0, y: 0, yw: 0}\n"
    )
    with pytest.raises(ConfigError, match=r"machines\[0\]\.yw"):
        load_layout(bad)


def test_sampled_views_follow_the_config_and_the_seed():
    layouts = [load_layout("paper-evaluation"), load_layout("grasping-challenge")]
    view = ViewConfig()
    for i in range(15):
        s = sample_scene(np.random.default_rng(i), layouts, paper_camera(), SceneConfig(), view)
        assert view.distance[0] - 1e-9 <= s.meta["distance"] <= view.distance[1] + 1e-9
        assert view.height[0] <= s.camera.position[2] <= view.height[1]
        # the camera stands within the bearing of the face normal and looks at the face
        T_m = {(lay.name, m.name): m for lay in layouts for m in lay.machines}[
            (s.meta["layout"], s.meta["machine"])
        ]
        n = np.array([np.cos(T_m.yaw), np.sin(T_m.yaw), 0.0]) * (
            -1 if s.meta["side"] == "output" else 1
        )
        assert relative_yaw(s.camera.T_world_camera, n) <= view.relative_yaw + 1e-9
    a = sample_scene(np.random.default_rng(99), layouts, paper_camera(), SceneConfig(), view)
    b = sample_scene(np.random.default_rng(99), layouts, paper_camera(), SceneConfig(), view)
    ra, rb = render(a.world, a.camera, a.settings), render(b.world, b.camera, b.settings)
    assert np.array_equal(ra.rgb, rb.rgb) and np.array_equal(ra.instance_ids, rb.instance_ids)


def test_level_views_keep_the_optical_axis_horizontal_and_put_the_target_in_its_column():
    cam = paper_camera()
    rng = np.random.default_rng(3)
    for _ in range(20):
        eye = np.array([*rng.uniform(-2, 2, 2), rng.uniform(0.85, 1.0)])
        target = eye + np.array([*rng.uniform(-1.0, 1.0, 2), rng.uniform(-0.1, 0.1)])
        u = rng.uniform(100, 540)
        T = _level(eye, target, u, cam, roll=0.0)
        assert abs(T[2, 2]) < 1e-12 and T[2, 1] == pytest.approx(-1.0)  # z level, y down
        (uv,), (depth,) = cam.with_pose(T).project(target[None])
        # pinhole by hand: the depth is the horizontal distance along the axis
        d = target - eye
        rho = float(d[:2] @ T[:2, 2])
        assert depth == pytest.approx(rho)
        assert uv[0] == pytest.approx(u, abs=1e-9)
        assert uv[1] == pytest.approx(cam.cy + cam.fy * (eye[2] - target[2]) / rho, abs=1e-9)
    layouts = [load_layout("paper-evaluation")]
    view = ViewConfig(height=(0.93, 0.93), roll=0.0, level=True, relative_yaw=0.5, bearing=0.5)
    for i in range(8):
        s = sample_scene(np.random.default_rng(i), layouts, cam, SceneConfig(), view)
        T = s.camera.T_world_camera
        assert abs(T[2, 2]) < 1e-12 and s.camera.position[2] == pytest.approx(0.93)


def test_effects_do_what_their_formulas_say():
    rng = np.random.default_rng(0)
    img = np.full((60, 80, 3), 100, np.uint8)
    out = exposure_white_balance(img, 1.2, (1.0, 0.5, 2.0))
    assert out[0, 0].tolist() == [120, 60, 240]
    assert exposure_white_balance(img, 3.0, (1, 1, 1))[0, 0].tolist() == [255, 255, 255]  # clipped
    noisy = sensor_noise(img, 4.0, rng)
    assert noisy.astype(float).std() == pytest.approx(4.0, rel=0.1)
    assert abs(noisy.astype(float).mean() - 100) < 0.5
    edge = np.zeros((40, 40, 3), np.uint8)
    edge[:, 20:] = 200
    blurred = gaussian_blur(edge, 2.0)
    assert 0 < blurred[20, 19, 0] < 200 and blurred[20, 0, 0] == 0
    jp = jpeg_roundtrip(noisy, 30)
    assert jp.shape == noisy.shape and not np.array_equal(jp, noisy)
    cfg = EffectsConfig()
    a = apply_effects(noisy, np.random.default_rng(5), cfg)
    b = apply_effects(noisy, np.random.default_rng(5), cfg)
    assert np.array_equal(a, b)


def test_effects_config_checks_its_ranges():
    with pytest.raises(ValueError, match="exposure"):
        EffectsConfig(exposure=(1.5, 0.5))
    with pytest.raises(ValueError, match="jpeg_quality"):
        EffectsConfig(jpeg_quality=(0, 90))


def test_bare_workpiece_probability_sets_the_share_of_bare_bases():
    layouts = [load_layout("paper-evaluation")]

    def bare_share(p: float) -> tuple[float, int]:
        parts = []
        for i in range(30):
            cfg = SceneConfig(bare_workpiece_probability=p)
            s = sample_scene(np.random.default_rng(i), layouts, paper_camera(), cfg, ViewConfig())
            parts += [len(o.primitives) for o in s.world.objects.values() if o.kind == "workpiece"]
        return float(np.mean(np.array(parts) == 1)), len(parts)

    share, n = bare_share(1.0)
    assert share == 1.0 and n > 200
    # otherwise bare means no ring (1 in 4) and no cap (0.4): 0.1, and p + (1 - p) 0.1
    for p, expected in ((0.0, 0.1), (0.4, 0.46)):
        share, n = bare_share(p)
        assert abs(share - expected) < 4 * np.sqrt(expected * (1 - expected) / n), (p, share)
    with pytest.raises(ValueError, match="bare_workpiece_probability"):
        SceneConfig(bare_workpiece_probability=1.5)
