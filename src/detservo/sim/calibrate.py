"""The detector's box-width bias in the robot's own frames, measured in simulated attempts.

The servo's depth comes from a box's width (``z = f W / w``, :mod:`detservo.geometry.
triangulate`), so a model whose boxes of a class come out a ratio r too wide puts that
object a fraction ``1 - 1/r`` nearer than it is: at r = 1.045 and 0.2 m that is 9 mm,
about all a pick allows. A test split's widths do not tell r: it depends on the views
and ranges the servo itself produces. :func:`record_pairs` runs attempts of a
bench protocol in the simulator with the exported model driving, exactly as the bench
runs them (rendered frames, the servo's own detector calls, its dithered fine-tune
frames), and in every frame pairs each object the camera sees whole (the oracle's exact
projected box ``t``) with the model's best-overlapping box ``b`` of its class (IoU > 0.3).
Pairs whose true box puts the object within ``max_depth`` of the camera,

    z_t = f_x W / (t_u2 - t_u1)  <=  max_depth,

are kept, and per class

    r = median over pairs of (b_u2 - b_u1) / (t_u2 - t_u1).

A class with fewer than ``min_pairs`` pairs gets null (not measured). The attempts take
every task of the protocol in turn (:func:`spread`) and are drawn from ``seed`` on (the
bench's own draws are 0 and 1; the default 1000 gives other start, navigation and
placement noise), so the bench stays a fair judge of the result. The model drives
uncalibrated while it is measured. :func:`calibrate` writes the ratio of the robot's
workpiece class (or of the classes asked for) into the card.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from detservo.atomic import atomic_file
from detservo.errors import DetservoError
from detservo.export.runtime import box_iou_one

MATCH_IOU = 0.3
"""A model box pairs with a true box of its class when they overlap by more than this."""


@dataclass(frozen=True)
class BoxPair:
    """One object in one frame: class, true box and the model's box (xyxy, pixels), the
    range its true box implies (m), and the task of the attempt it was seen in."""

    class_id: int
    true_box: tuple[float, float, float, float]
    box: tuple[float, float, float, float]
    range_m: float
    task: str = ""

    @property
    def width_ratio(self) -> float:
        return (self.box[2] - self.box[0]) / (self.true_box[2] - self.true_box[0])


def best_match(boxes, class_ids, true_box, class_id: int):
    """The box of class ``class_id`` overlapping ``true_box`` most, if by IoU > 0.3."""
    keep = np.asarray(class_ids, dtype=np.int64) == class_id
    if not keep.any():
        return None
    cand = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)[keep]
    ious = box_iou_one(np.asarray(true_box, dtype=np.float64), cand)
    i = int(np.argmax(ious))
    return cand[i] if ious[i] > MATCH_IOU else None


def frame_pairs(detections, truths, widths, fx: float, task: str = "") -> list[BoxPair]:
    """Pairs of one frame: ``detections`` as (box, class_id, score) or Detection,
    ``truths`` as (instance, class_id, box); ``widths[class_id]`` the class's width (m)."""
    from detservo.servo.tracking import Detection

    dets = [Detection.coerce(d) for d in detections]
    boxes = [d.box for d in dets]
    ids = [d.class_id for d in dets]
    out = []
    for _, cid, t in truths:
        w_px = float(t[2] - t[0])
        if widths[cid] is None or w_px <= 0:
            continue
        b = best_match(boxes, ids, t, int(cid))
        if b is not None:
            rng = fx * widths[cid] / w_px
            out.append(BoxPair(int(cid), tuple(map(float, t)), tuple(map(float, b)), rng, task))
    return out


def close_pairs(pairs: list[BoxPair], class_id: int, max_depth: float) -> list[BoxPair]:
    """The pairs of class ``class_id`` whose true box puts the object within ``max_depth``."""
    return [p for p in pairs if p.class_id == class_id and p.range_m <= max_depth]


def ratios_by_task(pairs: list[BoxPair], names: list[str], max_depth: float) -> dict:
    """Per class name and task: the pairs within ``max_depth`` and their median width
    ratio; how far apart these lie says whether one ratio per class can serve all views."""
    out: dict[str, dict] = {}
    for k, name in enumerate(names):
        close = close_pairs(pairs, k, max_depth)
        for task in sorted({p.task for p in close}):
            r = [p.width_ratio for p in close if p.task == task]
            entry = {"pairs": len(r), "width_ratio": round(float(np.median(r)), 4)}
            out.setdefault(name, {})[task] = entry
    return out


def median_ratios(
    pairs: list[BoxPair], names: list[str], max_depth: float, min_pairs: int
) -> dict[str, dict]:
    """Per class name: ``pairs`` (within ``max_depth``), and the median ``width_ratio``
    with its 10th and 90th percentiles (None below ``min_pairs`` pairs)."""
    out = {}
    for k, name in enumerate(names):
        r = np.array([p.width_ratio for p in close_pairs(pairs, k, max_depth)])
        entry: dict = {"pairs": len(r), "width_ratio": None, "p10": None, "p90": None}
        if len(r) >= min_pairs:
            p10, p90 = np.percentile(r, [10, 90])
            entry |= {"width_ratio": round(float(np.median(r)), 4)}
            entry |= {"p10": round(float(p10), 4), "p90": round(float(p90), 4)}
        out[name] = entry
    return out


def spread(n: int, starts: int, tasks: int) -> list[int]:
    """Indices ``start * tasks + task`` of ``n`` attempts that take every task in turn,
    each time from the next start: attempt ``k`` is task ``k mod T`` from start
    ``(k div T + k mod T) mod S``, so ``n <= S T`` attempts never repeat one."""
    return [((k // tasks + k % tasks) % starts) * tasks + k % tasks for k in range(n)]


def record_pairs(
    model: str | Path,
    n_attempts: int,
    seed: int = 1000,
    protocol: str = "paper-100",
    on_attempt: Callable[[int, str, str], None] | None = None,
    robot: str | None = None,
) -> list[BoxPair]:
    """Run ``n_attempts`` attempts of ``protocol`` (spread over its tasks) with the model's
    uncalibrated :class:`~detservo.servo.detector.Detector` driving and return every
    frame's :class:`BoxPair` list. ``on_attempt(done, task, outcome)`` is called after
    each attempt; ``robot``: a robot YAML path or shipped name (default robotino)."""
    from detservo.servo.robot import load_robot
    from detservo.sim.bench import attempts, bench_config, load_protocol
    from detservo.sim.simulation import Simulation

    proto = load_protocol(protocol)
    every = attempts(proto, seed=seed)
    if not 1 <= n_attempts <= len(every):
        raise DetservoError(f"--attempts must be between 1 and {len(every)}, got {n_attempts}")
    chosen = [every[k] for k in spread(n_attempts, len(proto.starts), len(proto.tasks))]
    from detservo.servo.detector import Detector

    detector = Detector(model, colour="RGB", threads=1, calibrated=False)
    widths = [c.width for c in detector.classes]
    robot_cfg = load_robot(robot)
    fx = float(robot_cfg.camera.K[0, 0])
    pairs: list[BoxPair] = []
    for done, a in enumerate(chosen, 1):
        sim = Simulation(
            a.task,
            a.start,
            layout=proto.layout,
            robot=robot_cfg,
            cfg=bench_config(render=True),
            seed=a.seed,
            detector=detector,
            start_index=a.start_index,
        )
        detect = sim.detect

        def paired(sim=sim, detect=detect, task=a.task):
            dets, rgb = detect()
            truths = sim.oracle.true_boxes(sim.camera_pose())
            pairs.extend(frame_pairs(dets, truths, widths, fx, task))
            return dets, rgb

        sim.detect = paired
        outcome = sim.run().outcome
        if on_attempt is not None:
            on_attempt(done, a.task, outcome)
    return pairs


def check_request(
    model: str | Path,
    max_depth: float,
    min_pairs: int,
    classes: list[str] | None = None,
    robot: str | None = None,
    protocol: str = "paper-100",
    n_attempts: int = 1,
) -> tuple[Path, dict, set[str]]:
    """Refuse a calibration that cannot run, before any attempt: the card's path, the card
    and the class names the card will take (:func:`calibrate`)."""
    from detservo.export.card import card_path, read_card
    from detservo.servo.robot import load_robot
    from detservo.sim.bench import load_protocol

    proto = load_protocol(protocol)
    total = len(proto.starts) * len(proto.tasks)
    if not 1 <= n_attempts <= total:
        raise DetservoError(f"--attempts must be between 1 and {total}, got {n_attempts}")
    if not 0 < max_depth <= 5:
        raise DetservoError(f"--max-depth must be in (0, 5] metres, got {max_depth}")
    if min_pairs < 1:
        raise DetservoError(f"--min-pairs must be at least 1, got {min_pairs}")
    path = card_path(model)
    card = read_card(path)
    names = [c["name"] for c in card["classes"]]
    given = classes is not None
    if not given:
        classes = [load_robot(robot).tracking.workpiece_class]
    unknown = sorted(set(classes) - set(names))
    if unknown:
        what = "--class" if given else "the robot's tracking.workpiece_class"
        raise DetservoError(
            f"{what} {', '.join(unknown)}: not a class of the model ({', '.join(names)})",
            where=path,
        )
    return path, card, set(classes)


def calibrate(
    model: str | Path,
    n_attempts: int = 30,
    seed: int = 1000,
    protocol: str = "paper-100",
    max_depth: float = 0.35,
    min_pairs: int = 50,
    out: str | Path | None = None,
    command: str = "",
    on_attempt: Callable[[int, str, str], None] | None = None,
    classes: list[str] | None = None,
    robot: str | None = None,
) -> dict:
    """Measure the model's width ratios (module doc), write them into its card's
    ``calibration`` block and return that block; with ``out``, also write
    ``calibration.json`` (the block, the ratios by task and every pair) and
    ``width_ratio.png``. ``classes``: the class names whose ratio the card takes
    (default the robot's ``tracking.workpiece_class``, the yaw-symmetric object); the
    others are measured and reported but get null there."""
    from detservo.export.card import sealed_calibration, validate_card, write_card

    path, card, applied = check_request(
        model, max_depth, min_pairs, classes, robot, protocol, n_attempts
    )
    names = [c["name"] for c in card["classes"]]
    pairs = record_pairs(model, n_attempts, seed, protocol, on_attempt=on_attempt, robot=robot)
    per_class = median_ratios(pairs, names, max_depth, min_pairs)
    block = {
        "width_ratio": {
            n: e["width_ratio"] if n in applied else None for n, e in per_class.items()
        },
        "measured": {n: e["width_ratio"] for n, e in per_class.items()},
        "pairs": {n: e["pairs"] for n, e in per_class.items()},
        "p10_p90": {n: [e["p10"], e["p90"]] for n, e in per_class.items()},
        "max_depth_m": max_depth,
        "protocol": protocol,
        "robot": robot or "robotino",
        "attempts": n_attempts,
        "seed": seed,
        "command": command,
    }
    block = sealed_calibration(card, block)
    card = {**card, "calibration": block}
    validate_card(card, path)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        with atomic_file(out / "calibration.json", overwrite=True) as tmp:
            rows = [p.__dict__ | {"width_ratio": p.width_ratio} for p in pairs]
            by_task = ratios_by_task(pairs, names, max_depth)
            dump = {"calibration": block, "by_task": by_task, "pairs": rows}
            tmp.write_text(json.dumps(dump), encoding="utf-8")
        plot_width_ratios(pairs, names, block, out / "width_ratio.png")
    write_card(path, card)
    return block


def plot_width_ratios(pairs: list[BoxPair], names: list[str], block: dict, path: Path) -> None:
    """Width ratio against range, one panel per class, with the calibrated median."""
    from detservo.sim.plots import _plt

    plt = _plt()
    if plt is None:
        return
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.4), squeeze=False)
    for k, (ax, name) in enumerate(zip(axes[0], names, strict=True)):
        own = [p for p in pairs if p.class_id == k]
        ax.scatter([p.range_m for p in own], [p.width_ratio for p in own], s=4, alpha=0.4)
        r, taken = block["measured"][name], block["width_ratio"][name] is not None
        if r is not None:
            label = f"median to {block['max_depth_m']} m: {r}" + ("" if taken else " (not applied)")
            ax.axhline(r, color="#d62728", lw=1, ls="-" if taken else ":", label=label)
            ax.legend(loc="upper right", fontsize=8)
        ax.axhline(1.0, color="k", lw=0.5)
        ax.axvline(block["max_depth_m"], color="#9e9e9e", lw=0.8, ls="--")
        ax.set(title=f"{name} ({block['pairs'][name]} pairs)", xlabel="range from true box (m)")
        ax.set_xlim(0.0, 1.5)
        ax.set_ylim(0.7, 1.3)
    axes[0][0].set_ylabel("box width / true width")
    fig.tight_layout()
    with atomic_file(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
