"""How far off is a workpiece's depth in the servo's own frames, from the box width and
from the box's lower edge with the support's known height?

The camera is level and rides at a fixed height (``kinematics``), and a workpiece stands on
a belt or shelf of known height (``targets.MachineGeometry``), so the vertical offset
``y_b`` (camera optical frame, y down) from the camera to the workpiece's bottom is known
before any image is seen. The lowest image point of the cylinder is the near edge of its
bottom circle, at depth ``z - r``, so the lower box edge alone gives

    z_edge = y_b / dy_b + r,          dy_b = (v2 - cy) / fy,

beside the width cue of :func:`detservo.geometry.triangulate` (``z_width``, the exact
cylinder). This script runs pick attempts of the bench in the simulator with the exported
model, and for every frame in which the model and the oracle both see the workpiece
records both cues' depth error against the true position (and the true box's, to check
the geometry), by true depth. It prints, per depth bin, the median offset of each box
edge from the true box's (pixels, u1 v1 u2 v2) and the width and height ratios, the
median |error| and bias per cue, the correlation of the two cues' errors, and the
inverse-variance fusion's error.

    python studies/depth_cue_study.py --model export/ssdlite-rcll.onnx \
        --attempts 30 --out runs/depth-cues.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from pathlib import Path

import numpy as np

from detservo.geometry.triangulate import triangulate
from detservo.servo.robot import load_robot
from detservo.sim.bench import _detector, bench_config, load_protocol
from detservo.sim.bench import attempts as bench_attempts
from detservo.sim.calibrate import best_match
from detservo.sim.oracle import rigid_inverse
from detservo.sim.simulation import Simulation

WORKPIECE = 0


def edge_depth(box, K, y_b: float, radius: float) -> float:
    """``z_edge = y_b / dy_b + r`` (module docstring); NaN when the edge is not below the
    principal point."""
    dy_b = (box[3] - K[1, 2]) / K[1, 1]
    return y_b / dy_b + radius if dy_b > 1e-3 else math.nan


def record(model_path: str, attempts: int, seed0: int = 0) -> list[dict]:
    proto = load_protocol("paper-100")
    robot = load_robot(None)
    det = _detector(model_path)
    cls = det.classes[WORKPIECE]
    K = robot.camera.K
    rows: list[dict] = []
    picks = [(a.start_index, a.task) for a in bench_attempts(proto) if a.task.startswith("pick")]
    for i, (start, task) in enumerate(picks[:attempts]):
        sim = Simulation(
            task,
            tuple(proto.starts[start]),
            layout=proto.layout,
            robot=robot,
            cfg=bench_config(render=True),
            seed=seed0 + i,
            detector=det,
            start_index=start,
        )
        detect = sim.detect

        def logged(sim=sim, detect=detect, task=task, start=start):
            dets, rgb = detect()
            T = sim.camera_pose()
            truth = [b for _, c, b in sim.oracle.true_boxes(T) if c == WORKPIECE]
            p_cam = (rigid_inverse(T) @ np.append(sim.wp.T_world_object[:3, 3], 1.0))[:3]
            box = None
            if truth and dets and 0 < p_cam[2] < 1.5:
                box = best_match(
                    [d.box for d in dets], [d.class_id for d in dets], truth[0], WORKPIECE
                )
            if box is not None:
                rows.append(
                    {
                        "task": task,
                        "start": start,
                        "true": p_cam.tolist(),
                        "true_box": np.asarray(truth[0], dtype=np.float64).tolist(),
                        "box": box.tolist(),
                    }
                )
            return dets, rgb

        sim.detect = logged
        res = sim.run()
        print(f"{i + 1}/{len(picks)} {task} start {start}: {res.outcome}", flush=True)
    for r in rows:
        y_b, r_ = r["true"][1], 0.5 * cls.width
        for key, box in (("model", r["box"]), ("truebox", r["true_box"])):
            p = triangulate(box, K, cls.width, cls.height, method="exact")
            r[f"{key}_width"] = float(p[2])
            r[f"{key}_edge"] = edge_depth(box, K, y_b, r_)
    return rows


def summarise(rows: list[dict], bins=(0.15, 0.25, 0.35, 0.5, 0.8, 1.5)) -> dict:
    z = np.array([r["true"][2] for r in rows])
    out = {}
    for lo, hi in itertools.pairwise(bins):
        sel = [r for r, zz in zip(rows, z, strict=True) if lo <= zz < hi]
        if len(sel) < 5:
            continue
        zt = np.array([r["true"][2] for r in sel])
        ew = np.array([r["model_width"] for r in sel]) - zt
        ee = np.array([r["model_edge"] for r in sel]) - zt
        tw = np.array([r["truebox_width"] for r in sel]) - zt
        te = np.array([r["truebox_edge"] for r in sel]) - zt
        ok = np.isfinite(ee)
        vw, ve = np.var(ew[ok]), np.var(ee[ok])
        wgt = ve / (vw + ve) if ok.sum() > 2 else 1.0
        fused = wgt * ew[ok] + (1 - wgt) * ee[ok]
        b, t = np.array([r["box"] for r in sel]), np.array([r["true_box"] for r in sel])
        out[f"{lo:.2f}-{hi:.2f} m"] = {
            "frames": len(sel),
            "true_width_px": float(np.median(t[:, 2] - t[:, 0])),
            "edge_bias_px": np.round(np.median(b - t, axis=0), 2).tolist(),  # u1 v1 u2 v2
            "width_ratio": float(np.median((b[:, 2] - b[:, 0]) / (t[:, 2] - t[:, 0]))),
            "height_ratio": float(np.median((b[:, 3] - b[:, 1]) / (t[:, 3] - t[:, 1]))),
            "width_median_abs_mm": 1e3 * float(np.median(np.abs(ew))),
            "width_bias_mm": 1e3 * float(np.median(ew)),
            "edge_median_abs_mm": 1e3 * float(np.median(np.abs(ee[ok]))) if ok.any() else None,
            "edge_bias_mm": 1e3 * float(np.median(ee[ok])) if ok.any() else None,
            "truebox_width_max_abs_mm": 1e3 * float(np.max(np.abs(tw))),
            "truebox_edge_max_abs_mm": 1e3 * float(np.nanmax(np.abs(te))),
            "correlation": float(np.corrcoef(ew[ok], ee[ok])[0, 1]) if ok.sum() > 2 else None,
            "fused_weight_width": float(wgt),
            "fused_median_abs_mm": 1e3 * float(np.median(np.abs(fused))) if ok.any() else None,
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="export/ssdlite-rcll.onnx")
    ap.add_argument("--attempts", type=int, default=20, help="pick attempts (of the 70)")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    rows = record(a.model, a.attempts)
    summary = summarise(rows)
    print(json.dumps(summary, indent=1))
    if a.out:
        a.out.write_text(json.dumps({"summary": summary, "frames": rows}), encoding="utf-8")


if __name__ == "__main__":
    main()
