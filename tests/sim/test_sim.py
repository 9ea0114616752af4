"""The simulator, the oracle and the open-loop baseline's sensing, checked against
independent references: the renderer's label boxes, hand-placed poses, known machine
poses, binomial statistics."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from detservo.geometry.camera import Camera
from detservo.geometry.planar import compose
from detservo.scene import compute_labels, render
from detservo.servo.kinematics import T_odom_camera
from detservo.sim.openloop import fit_face, footprint_segments, load_baseline, ray_cast
from detservo.sim.oracle import OracleConfig, OracleDetector
from detservo.sim.simulation import SimConfig, Simulation

BS = (-1.5, 1.475, 0.0)


def _search_view(sim, back=0.5):
    """Camera pose looking at the task's face from ``back`` m before its support point."""
    p = sim.true_support()
    pose = compose((p[0], p[1], 0.0), (-back - 0.183 + 0.07, 0.0, 0.0))  # facing +x (output face)
    return T_odom_camera(pose, (0.0, 0.0, 0.03), sim.robot)


def test_analytic_oracle_matches_rendered_labels():
    # the output face of C-BS faces -x: the robot looks along +x at it
    sim = Simulation("pick:C-BS:output", (-3.0, 1.475, 0.0), seed=3)
    T = _search_view(sim)
    cam = sim.robot.camera
    res = render(
        sim.world, Camera(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, T_world_camera=T)
    )
    rendered = {lab.instance: lab.box for lab in compute_labels(res, sim.world)}
    analytic = {inst: box for inst, _, box in sim.oracle.true_boxes(T)}
    assert sim.wp.instance in analytic and sim.wp.instance in rendered
    common = set(rendered) & set(analytic)
    assert common, (rendered, analytic)
    for inst in common:
        # the renderer covers a pixel within half a pixel of the surface; box = pixel centres
        np.testing.assert_allclose(analytic[inst], rendered[inst], atol=1.5)


def test_oracle_noise_and_misses_follow_their_config():
    sim = Simulation("pick:C-BS:output", (-3.0, 1.475, 0.0), seed=3)
    T = _search_view(sim)
    truth = {cid: box for _, cid, box in sim.oracle.true_boxes(T)}
    cam = sim.robot.camera
    orc = OracleDetector(
        sim.world, cam.K, (cam.width, cam.height), OracleConfig(noise_px=2.0, miss=0.3), seed=11
    )
    n, got, resid = 3000, 0, []
    for _ in range(n):
        for box, cid, _ in orc.analytic(T):
            if cid == 0:
                got += 1
                resid.append(box - truth[0])
    p_miss = 1 - got / n
    assert abs(p_miss - 0.3) < 4 * math.sqrt(0.3 * 0.7 / n)
    r = np.concatenate(resid)
    assert abs(r.mean()) < 4 * 2.0 / math.sqrt(len(r))
    assert abs(r.std() - 2.0) < 0.1
    # false positives: Poisson mean per frame
    fp = OracleDetector(
        sim.world, cam.K, (cam.width, cam.height), OracleConfig(false_positives=0.5), seed=1
    )
    extra = [len(fp.analytic(np.eye(4))) for _ in range(2000)]  # identity pose sees nothing
    assert abs(np.mean(extra) - 0.5) < 4 * math.sqrt(0.5 / 2000)


def test_clean_pick_and_put_succeed_and_seed_repeats():
    for task in ("pick:C-BS:output", "put:C-RS1:slide"):
        a = Simulation(task, (-2.5, 1.5, 0.0), seed=5).run()
        assert a.success, a.outcome
        assert a.grasp_error_m < 0.005
        assert a.transitions[-1]["to"] == "Done"
        b = Simulation(task, (-2.5, 1.5, 0.0), seed=5).run()
        assert (a.time_s, a.transitions, a.grasp_error_m) == (
            b.time_s,
            b.transitions,
            b.grasp_error_m,
        )
    c = Simulation("pick:C-BS:output", (-2.5, 1.5, 0.0), seed=6).run()
    assert c.grasp_error_m != a.grasp_error_m or c.time_s != a.time_s


def _place_ee_over(sim, xy, yaw=0.0):
    """Put the base so that the end effector (axes at 0) is over world point ``xy``."""
    ox = sim.robot.gripper.origin_in_base[0]
    sim.base.set_pose((xy[0] - ox * math.cos(yaw), xy[1] - ox * math.sin(yaw), yaw))
    sim.grip.set_target((0.0, 0.0, 0.0), 0.0)
    sim.grip.advance(30.0)


def test_pick_rule_tolerance():
    sim = Simulation("pick:C-BS:output", (-3.0, 1.475, 0.0), seed=2)
    wp = sim.wp.T_world_object[:3, 3]
    _place_ee_over(sim, wp[:2] + np.array([0.0, 0.008]))
    ok, d, _ = sim.check_pick()
    assert ok and d == pytest.approx(0.008, abs=1e-4)
    _place_ee_over(sim, wp[:2] + np.array([0.0, 0.012]))
    ok, d, why = sim.check_pick()
    assert not ok and "missed" in why


def test_put_rule_bounds():
    sim = Simulation("put:C-CS1:input", (-2.0, 2.5, 0.0), seed=2)
    M = sim.M
    on_belt = compose(M, (0.15, 0.0, 0.0))
    off_end = compose(M, (0.175, 0.0, 0.0))  # the workpiece would hang over the belt end
    sideways = compose(M, (0.15, 0.02, 0.0))
    for p, want in ((on_belt, True), (off_end, False), (sideways, False)):
        _place_ee_over(sim, p[:2], yaw=M[2] + math.pi)
        sim.grip.set_target((0.0, 0.0, 0.03), 30.0)  # release 3.0 cm over the belt's end
        sim.grip.advance(60.0)
        ok, _, why = sim.check_put()
        assert ok == want, (p, why)


def test_base_collision_detected():
    sim = Simulation("pick:C-BS:output", (-3.0, 1.475, 0.0), seed=2)
    sim.base.set_pose((BS[0] - 0.175 - 0.225 - 0.01, BS[1], 0.0))
    clear, hit = sim.base_collision()
    assert hit is None and clear == pytest.approx(0.01, abs=1e-9)
    sim.base.set_pose((BS[0] - 0.175 - 0.2, BS[1], 0.0))
    clear, hit = sim.base_collision()
    assert hit is not None and "C-BS" in hit and clear < 0


def test_ray_cast_hand_case():
    seg = np.array([[[1.0, -1.0], [1.0, 1.0]], [[2.0, -1.0], [2.0, 1.0]]])
    r = ray_cast((0.0, 0.0), np.array([0.0, math.pi / 4, math.pi]), seg, 10.0)
    assert r[0] == pytest.approx(1.0)
    assert r[1] == pytest.approx(math.sqrt(2))
    assert math.isinf(r[2])


def test_lidar_line_fit_recovers_the_machine_face():
    cfg = load_baseline()
    M = (-2.518, 3.518, -2.356)
    rng = np.random.default_rng(0)
    base = compose(M, (0.175 + 0.5, 0.1, math.pi))  # facing the input face
    rel = np.arange(-1.0, 1.0, cfg.lidar.angle_step)
    r = ray_cast(base[:2], base[2] + rel, footprint_segments(M), 5.0)
    r = r + rng.normal(0.0, cfg.lidar.range_sigma, len(r))
    ok = np.isfinite(r)
    pts = np.c_[r[ok] * np.cos(rel[ok]), r[ok] * np.sin(rel[ok])]  # base frame
    near = np.abs(pts[:, 0] - 0.5) < 0.1
    centre, n, rms = fit_face(pts[near], (0.0, 0.0))
    true_centre = np.array([0.5, 0.1])  # the face centre seen from the base (hand-computed)
    assert np.linalg.norm(centre - true_centre) < 0.01
    assert (
        abs(math.atan2(n[1], n[0]) - math.pi) < 0.02 or abs(math.atan2(n[1], n[0]) + math.pi) < 0.02
    )
    assert rms == pytest.approx(cfg.lidar.range_sigma, rel=0.3)


def test_open_loop_attempt_and_its_standstills():
    res = Simulation("pick:C-BS:output", (-2.5, 1.5, 0.0), seed=4, method="open-loop").run()
    assert res.success, res.outcome
    cfg = load_baseline()
    tr = {t["to"]: t["t"] for t in res.transitions}
    assert tr["MoveToApproach"] - tr["LidarScan"] >= cfg.lidar.standstill_s - 1e-9
    assert tr["MoveBaseAndGripper"] - tr["DepthScan"] >= cfg.depth.standstill_s - 1e-9
    # the base stands still while it measures
    still = [c for c in res.trace if c.state in ("LidarScan", "DepthScan")]
    assert still and all(np.all(c.base_velocity == 0) for c in still)


def test_rendered_run_with_video_sink():
    frames = []
    sim = Simulation(
        "pick:C-BS:output",
        (-2.5, 1.5, 0.0),
        seed=1,
        cfg=SimConfig(t_max=3.0),
        frame_sink=lambda rgb, d, o: frames.append(rgb.shape),
    )
    res = sim.run()
    assert frames and frames[0] == (480, 640, 3)
    assert len(frames) == len(res.trace)


def test_exported_model_drives_the_simulator(exported, tmp_path):
    """The model path: rendered frames through the robot-side ONNX Detector into the servo
    (the toy model's classes stand in for the RCLL ones; quality is irrelevant here), and
    the video sink draws its Detection objects."""
    import dataclasses

    from detservo.servo.detector import Detector
    from detservo.servo.robot import load_robot
    from detservo.sim.plots import VideoSink

    path, _card = exported
    det = Detector(path, colour="RGB", threads=1)
    names = [c.name for c in det.classes]
    robot = load_robot()
    robot = dataclasses.replace(
        robot,
        tracking=dataclasses.replace(
            robot.tracking, workpiece_class=names[0], conveyor_class=names[1], slide_class=names[2]
        ),
    )
    calls = []

    def counting(rgb):
        calls.append(rgb.shape)
        return det(rgb)

    counting.classes = det.classes  # the simulator reads the classes off the detector
    sink = VideoSink(tmp_path / "v.mp4", fps=15)
    sim = Simulation(
        "pick:C-BS:output",
        (-2.5, 1.5, 0.0),
        robot=robot,
        seed=0,
        cfg=SimConfig(t_max=1.0),
        detector=counting,
        frame_sink=sink,
    )
    res = sim.run()
    assert calls and calls[0] == (480, 640, 3) and len(calls) == len(res.trace)
    assert all(np.all(np.abs(c.base_velocity) <= 0.35 + 1e-9) for c in res.trace)
    assert sink.close() is not None and (tmp_path / "v.mp4").stat().st_size > 0


def test_open_loop_renders_and_detects_nothing():
    # the baseline's sensing is LiDAR + depth stage; a camera model in the loop would only
    # cost time (the bench runs both methods with the same --model)
    calls, frames = [], []

    def detector(rgb):
        calls.append(rgb.shape)
        return []

    start, cfg = (-2.5, 1.5, 0.0), SimConfig(t_max=6.0)
    kw = {"seed": 4, "method": "open-loop", "cfg": cfg}
    res = Simulation("pick:C-BS:output", start, detector=detector, **kw).run()
    # a video sink still gets every frame (rendered, oracle-labelled): same motion
    sink = Simulation(
        "pick:C-BS:output", start, frame_sink=lambda rgb, d, o: frames.append(len(d)), **kw
    ).run()
    assert calls == [] and all(c.detections == 0 for c in res.trace)
    assert len(frames) == len(sink.trace) and max(frames) > 0
    assert [c.pose for c in res.trace] == [c.pose for c in sink.trace]


def _distorted_robot(dist=(-0.2, 0.05, 0.0, 0.0, 0.0)):
    from detservo.servo.robot import load_robot

    robot = load_robot()
    return dataclasses.replace(robot, camera=dataclasses.replace(robot.camera, dist=dist))


def test_distorted_camera_oracle_matches_rendered_labels():
    """With lens distortion the analytic oracle (distorts its outline points) and the
    renderer (draws a distorted canvas) still give the same boxes."""
    robot = _distorted_robot()
    sim = Simulation("pick:C-BS:output", (-3.0, 1.475, 0.0), robot=robot, seed=3)
    cam = robot.camera
    # the camera moved sideways and up (optical frame): the workpiece at the
    # centre and towards the corners, where the lens bends most
    for shift in ((0.0, 0.0), (0.18, -0.1), (-0.18, -0.1)):
        T = _search_view(sim) @ np.array(
            [[1, 0, 0, shift[0]], [0, 1, 0, shift[1]], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float
        )
        res = render(
            sim.world,
            Camera(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, cam.dist, T),
        )
        rendered = {lab.instance: lab.box for lab in compute_labels(res, sim.world)}
        analytic = {inst: box for inst, _, box in sim.oracle.true_boxes(T)}
        pinhole = OracleDetector(sim.world, cam.K, (cam.width, cam.height)).true_boxes(T)
        assert sim.wp.instance in analytic and sim.wp.instance in rendered
        np.testing.assert_allclose(analytic[sim.wp.instance], rendered[sim.wp.instance], atol=1.5)
        if shift[0]:
            bent = {inst: box for inst, _, box in pinhole}[sim.wp.instance]
            assert np.abs(bent - rendered[sim.wp.instance]).max() > 3.0  # distortion matters


def test_clean_pick_and_put_with_a_distorted_camera():
    """The whole loop through a barrel-distorting lens. The final approach centres the
    object, where the lens bends least, so ignoring the distortion still grasps, but
    worse: measured 0.09 / 0.003 mm with the lens model against 0.59 / 1.6 mm without."""
    robot = _distorted_robot()
    for task in ("pick:C-BS:output", "put:C-RS1:slide"):
        res = Simulation(task, (-2.5, 1.5, 0.0), robot=robot, seed=5).run()
        assert res.success, res.outcome
        assert res.grasp_error_m < 0.0003


def _rails(world):
    """The belt guide rails of the world: its long thin aluminium boxes."""
    from detservo.scene.primitives import Box
    from detservo.scene.world import MPS_LENGTH_X, RAIL_THICKNESS

    return [
        p
        for p in world.primitives
        if isinstance(p, Box) and tuple(p.size[:2]) == (MPS_LENGTH_X, RAIL_THICKNESS)
    ]


def test_belt_workpieces_stand_between_the_rails_and_shelf_ones_keep_their_scatter():
    from detservo.scene.world import RAIL_THICKNESS, WP_RADIUS

    lateral = {"belt": [], "shelf": []}
    for seed in range(40):
        for task in ("pick:C-BS:output", "pick:C-RS1:input", "pick:C-CS1:shelf-left"):
            sim = Simulation(task, (0.0, 0.0, 0.0), seed=seed)
            c = sim.wp.T_world_object[:3, 3]
            kind = "shelf" if "shelf" in task else "belt"
            lateral[kind].append(sim._machine_local(c, sim.task.machine)[1])
            if kind == "belt":
                rails = _rails(sim.world)
                assert len(rails) == 2 * len(sim.layout.machines)
                for rail in rails:  # the cylinder clears each rail box it stands beside
                    x, y, _ = (np.linalg.inv(rail.T_world) @ np.append(c, 1.0))[:3]
                    if abs(x) <= rail.size[0] / 2 + WP_RADIUS:
                        assert abs(y) >= RAIL_THICKNESS / 2 + WP_RADIUS - 1e-9, (seed, task)
    belt, shelf = np.abs(lateral["belt"]), np.abs(lateral["shelf"])
    assert belt.max() <= 0.0025 + 1e-12
    # a normal of sigma 5 mm passes 2.5 mm in 62 % of draws: those rest against a rail
    assert 0.45 < np.mean(np.isclose(belt, 0.0025)) < 0.8
    assert np.mean(shelf > 0.0025) > 0.45 and shelf.max() > 0.008  # no rails on a shelf
