"""A dataset of the servo's own frames: what the gripper camera sees in simulated attempts.

``detservo data synth`` draws views at random; the servo sees the views along its own
approach (the base driving in, the gripper fine-tuning 0.15-0.25 m from a workpiece),
uncompressed and without the synth effects. :func:`record_servo_frames` runs attempts
of bench protocols in the simulator, the oracle detector driving on rendered frames,
and writes every ``every``-th rendered frame with its true labels
(:func:`detservo.scene.labels.compute_labels`, objects at least ``MIN_VISIBILITY``
visible, as the synth renders are labelled) into a canonical dataset, as PNG.

Attempts are drawn as the bench draws them, from draw ``seed`` on (the bench's own
draws are 0 and 1, so the default 1000 gives other base, navigation and placement
noise). Whole attempts go to one split (80 / 10 / 10 by attempt), so near-identical
neighbouring frames never straddle train and val. A frame byte-identical to one already
written (the camera standing while the fingers close) is skipped.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from detservo.datasets.canonical import DatasetWriter
from detservo.datasets.spec import DatasetSpec
from detservo.errors import DetservoError
from detservo.outputs import check_not_in_place
from detservo.progress import make_progress
from detservo.resources import shipped
from detservo.scene.labels import compute_labels
from detservo.servo.robot import load_robot
from detservo.sim.bench import attempts, bench_config, load_protocol
from detservo.sim.simulation import Simulation

MIN_VISIBILITY = 0.25
"""Objects less visible than this fraction get no label (as in ``rcll-synth.yaml``)."""

RENDERED_PER_ATTEMPT = 80
"""A low estimate of the frames one attempt renders, to size the draw of attempts."""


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


def split_of(attempt: int, seed: int) -> str:
    """The split of attempt number ``attempt``: train, val or test at 0.8 / 0.1 / 0.1."""
    u = np.random.default_rng([seed, attempt]).random()
    return "train" if u < 0.8 else ("val" if u < 0.9 else "test")


def record_servo_frames(
    out: str | Path,
    n: int,
    every: int = 8,
    seed: int = 1000,
    protocols: Sequence[str] = ("paper-100", "grasping-challenge"),
    overwrite: bool = False,
    command: str = "",
    name: str | None = None,
) -> dict[str, int]:
    """Write ``n`` servo frames as a canonical dataset at ``out``, named ``name`` (default:
    ``out``'s folder name, as the other dataset writers name theirs); returns the counts
    (``frames``, ``attempts``, ``duplicates`` skipped)."""
    if n < 1:
        raise DetservoError(f"--n must be at least 1, got {n}")
    if every < 1:
        raise DetservoError(f"--every must be at least 1, got {every}")
    if not protocols:
        raise DetservoError("name at least one protocol")
    check_not_in_place(out, protocols)
    robot = load_robot()
    cfg = bench_config(render=True)
    loaded = [load_protocol(name) for name in protocols]
    jobs = []
    for draw in range(seed, seed + 1000):
        for proto in loaded:
            jobs += [(proto, a) for a in attempts(proto, seed=draw)]
        if len(jobs) * RENDERED_PER_ATTEMPT >= n * every:
            break
    base = DatasetSpec.load(shipped("datasets") / "rcll.yaml")
    provenance = {
        **base.provenance,
        "source": "detservo data servo-frames",
        "command": command,
        "seed": seed,
        "every": every,
        "protocols": list(protocols),
    }
    spec = DatasetSpec(name or Path(out).name, base.classes, provenance)
    written = duplicates = done = 0
    seen: set[bytes] = set()
    with DatasetWriter(out, spec, overwrite=overwrite) as writer, make_progress() as progress:
        task = progress.add_task("servo frames", total=n)
        for k, (proto, a) in enumerate(jobs):
            if written >= n:
                break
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
                every=every,
            )
            res = sim.run()
            done += 1
            split = split_of(k, seed)
            for j, (rgb, labels) in enumerate(sim.kept):
                if written >= n:
                    break
                digest = hashlib.sha256(rgb.tobytes()).digest()
                if digest in seen:
                    duplicates += 1
                    continue
                seen.add(digest)
                name = writer.reserve_name(f"{split}/{k:04d}_{j:03d}.png")
                path = writer.images_dir / name
                path.parent.mkdir(parents=True, exist_ok=True)
                ok, png = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
                if not ok:
                    raise DetservoError("PNG encoding failed", where=path)
                path.write_bytes(png.tobytes())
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
                            "attempt": k,
                            "frame": j * every,
                            "outcome": res.outcome,
                        },
                    },
                )
                written += 1
                progress.advance(task)
    return {"frames": written, "attempts": done, "duplicates": duplicates}
