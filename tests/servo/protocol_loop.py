"""The paper's 100 tasks on the test loop (not the simulator): drive model with slip and
odometry drift, the analytic oracle with noise and misses, the navigation stand-in
(``servo/navigation.py``: 0.6 m/s, 1 rad/s, arrival scatter 3 cm / 0.03 rad), no grasp
physics. A task succeeds when the servo reports Done, the
end effector, at the moment the fingers close (pick) or open (put), is within 10 mm (xy,
true frame) of the true target, and the base disc never overlapped a machine while
servoing.

Run: ``.venv/bin/python -m tests.servo.protocol_loop [--method exact|paper] [--noise 3]
[--miss 0.3] [--slip 0.1] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from detservo.geometry.planar import compose
from detservo.servo.api import VisualServo
from detservo.servo.collision import min_clearance
from detservo.servo.kinematics import end_effector_in_base
from detservo.servo.robot import load_robot
from detservo.sim.drive import DriveNoise
from detservo.sim.navigation import NavConfig, NavigationStandIn

from .servo_loop import Oracle, box_corners_world, cylinder_world, run_drive_loop

MACHINES = {
    "C-BS": (-1.5, 1.475, 0.0),
    "C-CS1": (-2.518, 3.518, -2.356),
    "C-RS1": (-4.525, 2.5, -1.5708),
}
STARTS = [
    (-0.5, 4.5, math.pi),
    (-0.5, 4.5, -math.pi / 2),
    (-3.5, 3.5, math.pi),
    (-3.5, 3.5, 0.0),
    (-4.5, 1.5, -math.pi / 2),
    (-2.5, 1.5, math.pi / 2),
    (-2.5, 1.5, 0.0),
    (-2.5, 1.5, -math.pi / 2),
    (-0.5, 0.5, math.pi),
    (-0.5, 0.5, math.pi / 2),
]
TASKS = [
    "pick:C-CS1:shelf-left",
    "put:C-CS1:input",
    "pick:C-RS1:output",
    "put:C-RS1:input",
    "pick:C-BS:input",
    "put:C-RS1:slide",
    "pick:C-CS1:shelf-middle",
    "pick:C-BS:output",
    "pick:C-CS1:shelf-right",
    "pick:C-CS1:output",
]
SHELF = {"left": -0.30, "middle": -0.20, "right": -0.10}


def world(M, x, y, z):
    px, py, _ = compose(M, (x, y, 0.0))
    return np.array([px, py, z])


def scene_for(task, M, rng):
    """Oracle points, class id and the true release/grasp point (xy) for a task."""
    action, _, place = task.split(":")
    if action == "pick":
        j = rng.normal(0.0, 0.005, 2)  # workpiece placement scatter
        if place.startswith("shelf"):
            truth = world(M, 0.16 + j[0], SHELF[place.split("-")[1]] + j[1], 0.89)
        else:
            truth = world(M, (0.14 if place == "input" else -0.14) + j[0], j[1], 0.90)
        return cylinder_world(truth), 0, truth
    if place == "input":  # the belt-end label box; release 0.02 m into the machine
        pts = box_corners_world(M, (0.145, 0.175), (-0.015, 0.015), (0.88, 0.90))
        return pts, 1, world(M, 0.175 - 0.02, 0.0, 0.90)
    # the slide front: its walls hide the label's sides, so only the front face shows
    pts = box_corners_world(M, (0.26, 0.26), (-0.30925, -0.25075), (0.89, 0.91))
    return pts, 2, world(M, 0.26 - 0.02, -0.28, 0.91)


def run(method="exact", noise=3.0, miss=0.3, slip=0.1, seed=0):
    robot = load_robot()
    robot = dataclasses.replace(robot, tracking=dataclasses.replace(robot.tracking, method=method))
    rng = np.random.default_rng(seed)
    rows = []
    for si, start in enumerate(STARTS):
        for ti, task in enumerate(TASKS):
            s = seed * 1000 + si * 10 + ti
            M = MACHINES[task.split(":")[1]]
            pts, cls, truth = scene_for(task, M, rng)
            sv = VisualServo(robot)
            sv.start(task, M, 0.0)
            oracle = Oracle(
                pts,
                cls,
                robot.camera.K,
                (robot.camera.width, robot.camera.height),
                noise_px=noise,
                miss=miss,
                seed=s,
            )
            drive = DriveNoise(slip=slip, odom_scale=(0.01, 0.01, 0.01))
            nav = NavigationStandIn(NavConfig(), seed=s)
            outs, states = run_drive_loop(sv, oracle, start, drive, seed=s, t_max=90.0, nav=nav)
            step = "close" if task.startswith("pick") else "open"
            err = math.nan
            for o, (true_pose, _, grip) in zip(outs, states, strict=True):
                if o.step == step:
                    ee = end_effector_in_base(grip, robot)
                    c, sn = math.cos(true_pose[2]), math.sin(true_pose[2])
                    p = true_pose[:2] + np.array([c * ee[0] - sn * ee[1], sn * ee[0] + c * ee[1]])
                    err = float(np.linalg.norm(p - truth[:2]))
                    break
            # base clearance to every machine while servoing (the navigation stand-in
            # drives straight lines through anything, so Search is left out)
            clear = min(
                (
                    min_clearance(tuple(tp), robot.base.drive.radius, MACHINES.values())
                    for o, (tp, _, _) in zip(outs, states, strict=True)
                    if o.state != "Search"
                ),
                default=math.inf,
            )
            ok = bool(outs[-1].success) and err < 0.01 and clear > 0
            rows.append(
                {
                    "start": si,
                    "task": task,
                    "success": ok,
                    "time_s": outs[-1].t,
                    "error_mm": 1e3 * err,
                    "clearance_m": clear,
                    "state": outs[-1].state,
                    "reason": outs[-1].reason,
                }
            )
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="exact", choices=["exact", "paper"])
    ap.add_argument("--noise", type=float, default=3.0)
    ap.add_argument("--miss", type=float, default=0.3)
    ap.add_argument("--slip", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    rows = run(a.method, a.noise, a.miss, a.slip, a.seed)
    print(f"method {a.method}, noise {a.noise} px, miss {a.miss}, slip {a.slip}, seed {a.seed}")
    print(
        "| kind | attempts | successes | mean time s | median time s | median error mm | max error mm |"
    )
    print("|---|---|---|---|---|---|---|")
    for kind in ("pick", "put", "all"):
        sel = [r for r in rows if kind == "all" or r["task"].startswith(kind)]
        t = [r["time_s"] for r in sel if r["success"]]
        e = [r["error_mm"] for r in sel if np.isfinite(r["error_mm"])]
        print(
            f"| {kind} | {len(sel)} | {sum(r['success'] for r in sel)} | {np.mean(t):.1f} "
            f"| {np.median(t):.1f} | {np.median(e):.1f} | {np.max(e):.1f} |"
        )
    clear = [r["clearance_m"] for r in rows]
    print(
        f"collisions while servoing: {sum(c <= 0 for c in clear)}; "
        f"smallest base clearance {1e3 * min(clear):.0f} mm"
    )
    for r in rows:
        if not r["success"]:
            print(
                f"failed: start {r['start']} {r['task']}: {r['state']} ({r['reason']}), error {r['error_mm']:.1f} mm"
            )


if __name__ == "__main__":
    main()
