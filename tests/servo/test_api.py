"""VisualServo in a closed loop with ideal kinematics and an analytic oracle: it must
converge (grasp where the object really is), and stay within limits on any input."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from detservo.errors import DetservoError
from detservo.geometry.planar import compose
from detservo.servo.api import ObjectClass, VisualServo
from detservo.servo.kinematics import T_odom_camera, end_effector_in_base
from detservo.servo.robot import load_robot
from detservo.servo.sequencing import State

from .servo_loop import Oracle, box_corners_world, cylinder_world, project_box, run_loop

K_SIZE = (640, 480)
C_BS = (-1.5, 1.475, 0.0)
C_CS1 = (-2.518, 3.518, -2.356)
C_RS1 = (-4.525, 2.5, -1.5708)


def world_point(T_m, x, y, z):
    px, py, _ = compose(T_m, (x, y, 0.0))
    return np.array([px, py, z])


def ee_odom_at(outs, servo_pose_grip, step):
    """End effector (odom) when the grasp step ``step`` began."""
    for out, (pose, grip) in zip(outs, servo_pose_grip, strict=True):
        if out.step == step:
            ee = end_effector_in_base(grip, ROBOT_CFG)
            c, s = math.cos(pose[2]), math.sin(pose[2])
            return np.array(
                [pose[0] + c * ee[0] - s * ee[1], pose[1] + s * ee[0] + c * ee[1], ee[2]]
            )
    raise AssertionError(f"step {step} never reached")


ROBOT_CFG = VisualServo().robot


def run(task, machine, points, class_id, start, **kw):
    sv = VisualServo()
    sv.start(task, machine, 0.0)
    oracle = Oracle(
        points,
        class_id,
        sv.robot.camera.K,
        K_SIZE,
        noise_px=kw.pop("noise", 0.0),
        miss=kw.pop("miss", 0.0),
        seed=kw.pop("seed", 0),
    )
    outs, poses = run_loop(sv, oracle, start, record=True, **kw)
    return sv, outs, poses


def test_pick_from_output_converges_on_the_true_workpiece():
    truth = world_point(C_BS, -0.14 - 0.008, 0.012, 0.90)  # off the nominal spot
    sv, outs, poses = run("pick:C-BS:output", C_BS, cylinder_world(truth), 0, (-0.5, 0.5, math.pi))
    assert outs[-1].state == "Done" and outs[-1].success
    states = [tr.to_state for tr in sv.transitions]
    assert states == ["Search", "MoveBaseAndGripper", "FineTuneGripper", "OpenLoopGrasp", "Done"]
    ee = ee_odom_at(outs, poses, "close")
    assert np.linalg.norm(ee[:2] - truth[:2]) < 0.004
    assert ee[2] == pytest.approx(
        max(truth[2] + 0.035 - 0.05, ROBOT_CFG.gripper.origin_in_base[2]), abs=1.5e-3
    )
    assert any(o.fingers == "close" for o in outs)
    log = sv.result_json(outs[-1].t)
    assert (
        log["success"] is True
        and log["task"] == "pick:C-BS:output"
        and log["transitions"][0]["to"] == "Search"
    )


def test_pick_from_shelf_of_rotated_machine():
    truth = world_point(C_CS1, 0.16, -0.20 + 0.006, 0.89)
    _, outs, poses = run(
        "pick:C-CS1:shelf-middle", C_CS1, cylinder_world(truth), 0, (-3.5, 3.5, 0.0)
    )
    assert outs[-1].success
    ee = ee_odom_at(outs, poses, "close")
    assert np.linalg.norm(ee[:2] - truth[:2]) < 0.004


@pytest.mark.parametrize(
    "task,machine,box,start,support",
    [
        # the belt-end label: the last 0.03 m of the belt, 0.03 wide, 0.02 thick below the top
        (
            "put:C-CS1:input",
            C_CS1,
            ((0.145, 0.175), (-0.015, 0.015), (0.88, 0.90)),
            (-0.5, 4.5, math.pi),
            (0.175, 0.0, 0.90),
        ),
        (
            "put:C-RS1:slide",
            C_RS1,
            ((0.26, 0.26), (-0.28 - 0.02925, -0.28 + 0.02925), (0.89, 0.91)),
            (-4.5, 1.5, -math.pi / 2),
            (0.26, -0.28, 0.91),
        ),
    ],
)
def test_puts_servo_on_the_face_labels(task, machine, box, start, support):
    cls = 1 if "input" in task else 2
    pts = box_corners_world(machine, *box)
    sv, outs, poses = run(task, machine, pts, cls, start)
    assert outs[-1].success, [str(t) for t in sv.transitions]
    ee = ee_odom_at(outs, poses, "open")
    # expected release point: support point + 0.02 m into the machine (xy)
    into = world_point(machine, support[0] - 0.02, support[1], 0.0)
    assert np.linalg.norm(ee[:2] - into[:2]) < 0.006


@pytest.mark.parametrize("seed", [1, 2])
def test_pick_survives_misses_noise_and_slip(seed):
    truth = world_point(C_BS, 0.14, -0.01, 0.90)
    sv, outs, poses = run(
        "pick:C-BS:input",
        C_BS,
        cylinder_world(truth),
        0,
        (-0.5, 4.5, -math.pi / 2),
        noise=3.0,
        miss=0.3,
        seed=seed,
        slip=0.1,
    )
    assert outs[-1].success, [str(t) for t in sv.transitions]
    ee = ee_odom_at(outs, poses, "close")
    assert np.linalg.norm(ee[:2] - truth[:2]) < 0.01


SLIDE_BOX = ((0.26, 0.26), (-0.28 - 0.02925, -0.28 + 0.02925), (0.89, 0.91))


class MinWidth:
    """A detector that misses whatever is narrower than ``min_px`` in the image."""

    def __init__(self, oracle: Oracle, min_px: float):
        self.oracle, self.min_px = oracle, min_px

    def __call__(self, T_odom_cam):
        return [d for d in self.oracle(T_odom_cam) if d[0][2] - d[0][0] >= self.min_px]


def without_scan(robot):
    return dataclasses.replace(
        robot, sequencing=dataclasses.replace(robot.sequencing, search_scan=())
    )


def test_search_scan_finds_a_slide_too_small_to_detect_from_the_search_pose():
    pts = box_corners_world(C_RS1, *SLIDE_BOX)
    sv = VisualServo()
    sv.start("put:C-RS1:slide", C_RS1, 0.0)
    home = np.asarray(sv.robot.gripper.home)
    K = sv.robot.camera.K

    def width(grip):
        box = project_box(pts, T_odom_camera(sv.search_goal, grip, sv.robot), K, K_SIZE)
        return box[2] - box[0]

    # the first scan point takes the camera nearer: the slide grows from w0 to w1
    first = np.array([*sv.robot.sequencing.search_scan[0], home[2]])
    w0, w1 = width(home), width(first)
    min_px = (w0 + w1) / 2
    assert w0 < min_px < w1

    def attempt(servo):
        servo.start("put:C-RS1:slide", C_RS1, 0.0)
        det = MinWidth(Oracle(pts, 2, K, K_SIZE), min_px)
        return run_loop(servo, det, (-4.5, 1.5, -math.pi / 2), record=True, t_max=60)

    outs, _ = attempt(VisualServo(robot=without_scan(sv.robot)))
    assert outs[-1].state == "Failed" and "not found" in outs[-1].reason

    outs, poses = attempt(sv)
    assert outs[-1].success, [str(t) for t in sv.transitions]
    ee = ee_odom_at(outs, poses, "open")
    into = world_point(C_RS1, 0.26 - 0.02, -0.28, 0.0)
    assert np.linalg.norm(ee[:2] - into[:2]) < 0.006


def test_search_scan_visits_its_points_in_turn_while_nothing_is_seen():
    sv = VisualServo()
    sv.start("pick:C-BS:output", C_BS, 0.0)
    oracle = Oracle(np.zeros((0, 3)), 0, sv.robot.camera.K, K_SIZE)
    outs, _ = run_loop(sv, oracle, (-0.5, 0.5, math.pi), record=True, t_max=60)
    sent = [
        tuple(np.round(o.gripper_target, 6)) for o in outs if o.gripper_send and o.state == "Search"
    ]
    home = tuple(sv.robot.gripper.home)
    z = home[2]
    points = [(x, y, z) for x, y in sv.robot.sequencing.search_scan]
    assert len(points) >= 2 and sent[0] == home
    visited = sent[1:]
    # every target sent after home is the next scan point, round and round
    assert visited == [points[k % len(points)] for k in range(len(visited))]
    assert len(visited) > len(points)  # 30 s of search: at least one full round
    assert outs[-1].state == "Failed" and "not found" in outs[-1].reason


def with_preposition(robot, on: bool):
    return dataclasses.replace(
        robot,
        sequencing=dataclasses.replace(robot.sequencing, preposition_while_navigating=on),
    )


def test_seen_on_the_way_the_gripper_prepositions_before_navigation_arrives():
    # a workpiece in view from the start: with the option the gripper leaves home at the
    # first sighting, for the target MoveBaseAndGripper then keeps sending; without it it
    # stays home until Search ends, and the pick takes longer by the x axis's head start
    truth = world_point(C_BS, -0.14, 0.0, 0.90)
    home = tuple(load_robot().gripper.home)

    def attempt(on):
        sv = VisualServo(with_preposition(load_robot(), on))
        sv.start("pick:C-BS:output", C_BS, 0.0)
        oracle = Oracle(cylinder_world(truth), 0, sv.robot.camera.K, K_SIZE)
        outs, states = run_loop(sv, oracle, (-3.3, 1.475, 0.0), record=True)
        assert outs[-1].success
        search = [o for o in outs if o.state == "Search"]
        first_move = next(o for o in outs if o.state == "MoveBaseAndGripper")
        return outs, states, search, first_move

    outs_off, _, search, _ = attempt(False)
    assert all(tuple(o.gripper_target) == home for o in search)

    outs_on, states, search, first_move = attempt(True)
    assert search[0].measured and not np.allclose(search[0].gripper_target, home)
    # the pre-position moves with the estimate only: at the hand-over to Move it is the
    # target Move sends, to a millimetre
    assert np.abs(search[-1].gripper_target - first_move.gripper_target).max() < 1e-3
    i = len(search)
    assert states[i][1][0] > 0.02  # x axis already on its way when Search ends
    assert outs_on[-1].t < outs_off[-1].t - 0.5


def test_the_tracker_is_told_the_base_stands_exactly_in_fine_tune():
    truth = world_point(C_BS, -0.14, 0.005, 0.90)
    sv = VisualServo()
    sv.start("pick:C-BS:output", C_BS, 0.0)
    calls = []
    update = sv.tracker.update

    def spy(dets, T, standing=False):
        calls.append((sv.seq.state, standing))
        return update(dets, T, standing=standing)

    sv.tracker.update = spy
    oracle = Oracle(cylinder_world(truth), 0, sv.robot.camera.K, K_SIZE)
    outs, _ = run_loop(sv, oracle, (-0.5, 0.5, math.pi), record=True)
    assert outs[-1].success
    assert {s for s, _ in calls} == {State.SEARCH, State.MOVE, State.FINE_TUNE}
    assert all(standing == (state == State.FINE_TUNE) for state, standing in calls)


def test_lost_target_goes_back_to_search_and_fails_without_it():
    sv = VisualServo()
    sv.start("pick:C-BS:output", C_BS, 0.0)
    oracle = Oracle(np.zeros((0, 3)), 0, sv.robot.camera.K, K_SIZE)
    outs, _ = run_loop(sv, oracle, (-0.5, 0.5, math.pi), record=True, t_max=60)
    assert outs[-1].state == "Failed" and "not found" in outs[-1].reason
    assert all(o.nav_goal is not None for o in outs[:-1])


def test_commands_stay_within_limits_on_garbage_input():
    rng = np.random.default_rng(7)
    sv = VisualServo()
    sv.start("pick:C-BS:output", C_BS, 0.0)
    lim = np.array([a.v_max for a in sv.robot.base.axes()])
    lo, hi = sv.robot.gripper.travel_min(), sv.robot.gripper.travel_max()
    t = 0.0
    for i in range(1500):
        if i % 300 == 0:
            sv.start("pick:C-BS:output", C_BS, t)
        dets = []
        for _ in range(rng.integers(0, 4)):
            kind = rng.integers(0, 4)
            if kind == 0:
                box = [np.nan, 1, 2, 3]
            elif kind == 1:
                box = rng.uniform(-1e4, 1e4, 4)
            else:
                x1, y1 = rng.uniform(0, 600), rng.uniform(0, 440)
                box = [x1, y1, x1 + rng.uniform(0, 300), y1 + rng.uniform(0, 200)]
            dets.append((box, int(rng.integers(-1, 3)), float(rng.uniform(0, 1))))
        pose = (-2.05 + rng.normal(0, 0.05), 1.455 + rng.normal(0, 0.05), rng.normal(0, 0.1))
        if rng.random() < 0.05:
            pose = (np.nan, 0.0, 0.0)
        grip = rng.uniform(lo - 0.01, hi + 0.01)
        out = sv.step(t, pose, grip, detections=dets)
        assert np.all(np.isfinite(out.base_velocity)) and np.all(np.abs(out.base_velocity) <= lim)
        if out.gripper_target is not None:
            assert np.all(out.gripper_target >= lo - 1e-12) and np.all(
                out.gripper_target <= hi + 1e-12
            )
        t += 1 / 15


def test_invalid_odometry_holds_still():
    sv = VisualServo()
    sv.start("pick:C-BS:output", C_BS, 0.0)
    out = sv.step(0.1, (np.nan, 0.0, 0.0), (0.0, 0.0, 0.03), detections=[])
    assert np.all(out.base_velocity == 0) and "invalid odometry" in out.reason


def test_frame_goes_through_the_detector_and_errors_are_clear():
    seen = []

    def detector(frame):
        seen.append(frame)
        return []

    sv = VisualServo(detector=detector)
    sv.start("pick:C-BS:output", C_BS, 0.0)
    sv.step(0.0, (-2.2, 1.475, 0.0), (0, 0, 0.03), frame="FRAME")
    assert seen == ["FRAME"]
    bare = VisualServo()
    bare.start("pick:C-BS:output", C_BS, 0.0)
    with pytest.raises(DetservoError, match="no detector"):
        bare.step(0.0, (0, 0, 0), (0, 0, 0.03), frame="FRAME")
    with pytest.raises(DetservoError, match="nav_status"):
        bare.step(0.0, (0, 0, 0), (0, 0, 0.03), detections=[], nav_status="done")
    with pytest.raises(DetservoError, match="no task started"):
        VisualServo().step(0.0, (0, 0, 0), (0, 0, 0.03))
    odd = VisualServo(classes=[ObjectClass("person", 0.5, 1.7)])
    with pytest.raises(DetservoError, match="no class 'workpiece'"):
        odd.start("pick:C-BS:output", C_BS, 0.0)
    with pytest.raises(DetservoError, match="no physical width"):
        VisualServo(classes=[ObjectClass("workpiece", None, None)]).start(
            "pick:C-BS:output", C_BS, 0.0
        )


BLOCKED = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('torch', 'torchvision', 'albumentations', 'pycocotools'):
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
try:
    import torch
    raise SystemExit('torch was importable')
except ImportError:
    pass
import detservo.servo
from detservo.servo.api import VisualServo
sv = VisualServo()
sv.start('pick:C-BS:output', (-1.5, 1.475, 0.0), 0.0)
out = sv.step(0.0, (-2.2, 1.475, 0.0), (0.0, 0.0, 0.03), detections=[])
print('ok', out.state)
"""


def test_servo_runs_where_importing_torch_raises():
    r = subprocess.run([sys.executable, "-c", BLOCKED], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "ok Search"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pick_with_drive_ramps_slip_and_odometry_drift(seed):
    """The bench's stress case on this loop: 30 % missed detections, 3 px box noise, 10 %
    base slip, 1 % odometry scale error; the grasp is judged in the true frame."""
    from detservo.sim.drive import DriveNoise

    from .servo_loop import run_drive_loop

    truth = world_point(C_CS1, -0.14, 0.0, 0.90)
    sv = VisualServo()
    sv.start("pick:C-CS1:output", C_CS1, 0.0)
    oracle = Oracle(
        cylinder_world(truth), 0, sv.robot.camera.K, K_SIZE, noise_px=3.0, miss=0.3, seed=seed
    )
    noise = DriveNoise(slip=0.1, odom_scale=(0.01, 0.01, 0.01))
    outs, states = run_drive_loop(sv, oracle, (-2.5, 1.5, math.pi / 2), noise, seed=seed)
    assert outs[-1].success, [str(t) for t in sv.transitions]
    i = next(k for k, o in enumerate(outs) if o.step == "close")
    true_pose, _, grip = states[i]
    ee = end_effector_in_base(grip, ROBOT_CFG)
    c, s = math.cos(true_pose[2]), math.sin(true_pose[2])
    ee_world = true_pose[:2] + np.array([c * ee[0] - s * ee[1], s * ee[0] + c * ee[1]])
    assert np.linalg.norm(ee_world - truth[:2]) < 0.01
