"""Why does the servo not find the slide? Score of the model's best slide box in every frame.

Runs ``put:C-RS1:slide`` attempts of the bench in the simulator with the exported model
at the card's threshold (what the servo sees), while also running the model at score
0.05 on the same frames. For each frame where the oracle sees the slide whole it takes
the model's slide box that overlaps the true one most, and counts it as matched when the
IoU is over 0.5. It prints the frames, the true slide width (median, px), the matched
frames, their score percentiles (10th, 50th, 90th) and the fraction of frames with a
match at 0.25 or more.

    python training/experiments/slide_score_trace.py --starts 1 4 0
"""

from __future__ import annotations

import argparse

import numpy as np

from detservo.export.runtime import box_iou_one
from detservo.servo.benchmark import Attempt, _detector, attempts, bench_config, load_protocol
from detservo.servo.robot import load_robot
from detservo.servo.sim import Simulation

SLIDE = 2
TASK = "put:C-RS1:slide"


def trace(det, proto, attempt: Attempt, shown: float) -> dict:
    """One bench attempt (its start pose and seed); ``det`` runs at score 0.05."""
    sim = Simulation(
        attempt.task,
        attempt.start,
        layout=proto.layout,
        robot=load_robot(None),
        cfg=bench_config(render=True),
        seed=attempt.seed,
        detector=det,
        start_index=attempt.start_index,
    )
    detect, frames = sim.detect, []

    def logged():
        dets, rgb = detect()
        truth = [b for _, c, b in sim.oracle.true_boxes(sim.camera_pose()) if c == SLIDE]
        slides = [d for d in dets if d.class_id == SLIDE]
        score = None
        if truth and slides:
            iou = box_iou_one(np.asarray(truth[0], float), np.asarray([d.box for d in slides]))
            if iou.max() > 0.5:
                score = slides[int(np.argmax(iou))].score
        frames.append((truth[0][2] - truth[0][0] if truth else None, score))
        return [d for d in dets if d.score >= shown], rgb

    sim.detect = logged
    res = sim.run()
    seen = [f for f in frames if f[0] is not None]
    scores = np.array([s for _, s in seen if s is not None])
    return {
        "start": attempt.start_index,
        "outcome": res.outcome,
        "frames": len(frames),
        "slide_in_view": len(seen),
        "true_width_px": float(np.median([w for w, _ in seen])) if seen else None,
        "matched": int(scores.size),
        "score_p10_p50_p90": np.percentile(scores, [10, 50, 90]).round(3).tolist()
        if scores.size
        else None,
        "at_threshold": float((scores >= shown).sum() / len(seen)) if seen else None,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="export/ssdlite-rcll.onnx")
    ap.add_argument("--starts", type=int, nargs="+", default=[1, 4, 0])
    ap.add_argument("--threshold", type=float, default=0.25, help="what the servo is given")
    a = ap.parse_args()
    proto = load_protocol("paper-100")
    det = _detector(a.model, 0.05)
    slide_puts = {att.start_index: att for att in attempts(proto) if att.task == TASK}
    for start in a.starts:
        print(trace(det, proto, slide_puts[start], a.threshold), flush=True)


if __name__ == "__main__":
    main()
