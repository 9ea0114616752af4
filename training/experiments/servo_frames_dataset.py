"""A dataset of the servo's own frames: what the gripper camera sees during simulated attempts.

`detservo data synth` draws views at random; the servo sees the views along its own
approach (the base driving in, the gripper fine-tuning 0.15-0.25 m from a workpiece),
uncompressed and without the synth effects. This script runs attempts of the bench
protocols in the simulator, the oracle detector driving on rendered frames, and writes
every ``--every``-th rendered frame with its labels (``scene.labels.compute_labels``,
as the synth renders are labelled, ``min_visibility`` 0.25) into a canonical dataset,
as PNG. Attempt seeds are drawn with ``--seed`` (the bench's draws are 0 and 1, so the
default 1000 gives other base, navigation and placement noise); whole attempts go to one
split (80 / 10 / 10 by attempt), so near-identical neighbouring frames never straddle
train and val. A frame byte-identical to one already written (the camera standing while
the fingers close, or the same start pose in another draw) is skipped.

    python training/experiments/servo_frames_dataset.py --out datasets/rcll-servo-frames \
        --n 4000 --every 8
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import cv2
import numpy as np

from detservo.datasets.canonical import DatasetWriter
from detservo.datasets.spec import DatasetSpec
from detservo.progress import make_progress
from detservo.scene.labels import compute_labels
from detservo.servo.benchmark import attempts, bench_config, load_protocol
from detservo.servo.robot import load_robot
from detservo.servo.sim import Simulation

SPEC = Path(__file__).resolve().parents[2] / "datasets" / "rcll.yaml"
MIN_VISIBILITY = 0.25  # as the synth configs


class RecordingSimulation(Simulation):
    """A simulation that keeps every ``every``-th rendered frame with its true labels."""

    def __init__(self, *args, every: int, **kwargs):
        super().__init__(*args, **kwargs)
        self.every, self.seen, self.kept = every, 0, []

    def render_frame(self):
        res = super().render_frame()
        if self.seen % self.every == 0:
            self.kept.append((res.rgb, compute_labels(res, self.world, MIN_VISIBILITY)))
        self.seen += 1
        return res


def split_of(k: int, seed: int) -> str:
    u = np.random.default_rng([seed, k]).random()
    return "train" if u < 0.8 else ("val" if u < 0.9 else "test")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--n", type=int, default=4000, help="frames to write")
    ap.add_argument("--every", type=int, default=8, help="keep every k-th rendered frame")
    ap.add_argument("--seed", type=int, default=1000, help="attempt draw (bench: 0 and 1)")
    ap.add_argument("--protocols", nargs="+", default=["paper-100", "grasping-challenge"])
    args = ap.parse_args(argv)
    robot = load_robot()
    cfg = bench_config(render=True)
    protocols = [load_protocol(name) for name in args.protocols]
    jobs = []
    for draw in range(args.seed, args.seed + 1000):
        for proto in protocols:
            jobs += [(proto, a) for a in attempts(proto, seed=draw)]
        if len(jobs) * 10 >= args.n:  # about 37 frames an attempt at --every 8
            break
    base = DatasetSpec.load(SPEC)
    spec = DatasetSpec(
        "rcll-servo-frames",
        base.classes,
        {
            **base.provenance,
            "source": "training/experiments/servo_frames_dataset.py",
            "command": " ".join(["servo_frames_dataset.py", *sys.argv[1:]]),
            "seed": args.seed,
            "every": args.every,
        },
    )
    written, skipped, seen = 0, 0, set()
    with DatasetWriter(args.out, spec) as writer, make_progress() as progress:
        task = progress.add_task("frames", total=args.n)
        for k, (proto, a) in enumerate(jobs):
            sim = RecordingSimulation(
                a.task,
                a.start,
                layout=proto.layout,
                robot=robot,
                cfg=cfg,
                seed=a.seed,
                detector="oracle",
                method="vs",
                start_index=a.start_index,
                every=args.every,
            )
            res = sim.run()
            split = split_of(k, args.seed)
            for j, (rgb, labels) in enumerate(sim.kept):
                if written >= args.n:
                    break
                digest = hashlib.sha256(rgb.tobytes()).digest()
                if digest in seen:
                    skipped += 1
                    continue
                seen.add(digest)
                name = writer.reserve_name(f"{split}/{k:04d}_{j:03d}.png")
                path = writer.images_dir / name
                path.parent.mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
                writer.add_image(
                    split,
                    name,
                    rgb.shape[1],
                    rgb.shape[0],
                    np.array([lab.box for lab in labels], float).reshape(-1, 4),
                    np.array([lab.class_id for lab in labels], np.int64),
                    record_extra={
                        "servo": {
                            "protocol": proto.name,
                            "task": a.task,
                            "seed": a.seed,
                            "frame": j * args.every,
                            "outcome": res.outcome,
                        },
                    },
                )
                written += 1
                progress.advance(task)
            if written >= args.n:
                break
    print(
        f"wrote {args.out}: {written} frames of {k + 1} attempts "
        f"({skipped} duplicate frames skipped)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
