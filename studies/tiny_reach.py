"""How well the distribution-edge detector's assignment can place tiny boxes, by geometry.

A point p of stride s predicts a box as four distances from its centre, each in
[0, R s] (R the distributions' last bin), so every box it can predict contains p. A
ground-truth box g that holds no point centre of the finest level trains the nearest
one (:func:`detservo.training.task_aligned.candidates`); the best box that point can
predict is then the smallest box holding both g and p, and its IoU with g,

    IoU* = |g| / |hull(g, p)|,

is the ceiling of that box's localisation. This counts, over a split's tiny boxes
(sqrt(area) < 16 px in the frame, the evaluation's bin), how many hold a point centre
at the model's input size, and the ceiling IoU* of the others. With ``--predictions``
(a ``detservo eval`` predictions file of the split), it also counts the tiny boxes a
detection of their class (any score in the file) overlaps at IoU >= 0.5 and 0.75, and
the median of each box's best such IoU: missed boxes against misplaced ones.

    python studies/tiny_reach.py --data datasets/rcll-synth-v2 --split test --input 426x320 --input 384x288 \
        [--predictions runs/eval-step9/predictions-dfl-rcll-step9.json]
"""

from __future__ import annotations

import argparse
import json
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
from torchvision.ops import box_iou

from detservo.datasets.canonical import load
from detservo.evaluation.metrics import SIZE_BINS
from detservo.training.dfl_detector import REG_MAX, STRIDES, level_points
from detservo.training.task_aligned import candidates


@lru_cache(maxsize=8)
def input_points(width: int, height: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Every level's point centres (P, 2) and strides (P,) for a ``width`` x ``height`` input."""
    points, strides = [], []
    for s in STRIDES:
        p = level_points(-(-height // s), -(-width // s), s)
        points.append(p)
        strides.append(torch.full((len(p),), float(s)))
    return torch.cat(points), torch.cat(strides)


def point_reach(boxes: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """For boxes (N, 4) xyxy in the pixels of a ``width`` x ``height`` input: (N,) bool,
    the box holds a point centre it may train; (N,) the ceiling IoU* (1 where it holds
    one: its own distances can reach every edge)."""
    pts, strd = input_points(width, height)
    found = candidates(pts, strd, torch.as_tensor(boxes, dtype=torch.float32), REG_MAX).numpy()
    centres = pts.numpy()
    held = np.zeros(len(boxes), dtype=bool)
    ceiling = np.ones(len(boxes))
    for k, (g, row) in enumerate(zip(boxes, found, strict=True)):
        p = centres[row]
        inside = (p[:, 0] > g[0]) & (p[:, 0] < g[2]) & (p[:, 1] > g[1]) & (p[:, 1] < g[3])
        if inside.any():
            held[k] = True
            continue
        x, y = p[0]
        hull = (max(g[2], x) - min(g[0], x)) * (max(g[3], y) - min(g[1], y))
        ceiling[k] = (g[2] - g[0]) * (g[3] - g[1]) / hull
    return held, ceiling


def reach(data: str, split_name: str, width: int, height: int) -> dict:
    split = load(data)[split_name]
    lo, hi = SIZE_BINS["tiny"]
    held_all, ceilings = [], []
    for index, record in enumerate(split.images):
        boxes, _ = split.targets(index)
        size = np.sqrt(np.prod(boxes[:, 2:] - boxes[:, :2], axis=1))
        tiny = boxes[(size >= lo) & (size < hi)]
        if not len(tiny):
            continue
        scale = np.array([width / record["width"], height / record["height"]] * 2)
        held, ceiling = point_reach(tiny * scale, width, height)
        held_all.append(held)
        ceilings.append(ceiling[~held])
    held, c = np.concatenate(held_all), np.concatenate(ceilings)
    return {
        "input": f"{width} x {height}",
        "tiny": len(held),
        "hold a point": int(held.sum()),
        "train the nearest": len(c),
        "ceiling IoU median": float(np.median(c)) if len(c) else None,
        "ceiling >= 0.5": int((c >= 0.5).sum()),
        "ceiling >= 0.75": int((c >= 0.75).sum()),
    }


def tiny_found(data: str, split_name: str, predictions: str) -> dict:
    """Per tiny ground-truth box, the best IoU of a detection of its class (frame px)."""
    from detservo.datasets.boxes import xywh_to_xyxy

    split = load(data)[split_name]
    detections: dict[int, list[dict]] = {}
    for d in json.loads(Path(predictions).read_text()):
        detections.setdefault(d["image_id"], []).append(d)
    lo, hi = SIZE_BINS["tiny"]
    best = []
    for record in split.images:
        found = detections.get(record["id"], [])
        for a in split.annotations_of(record["id"]):
            if a.get("iscrowd", 0) or not lo <= np.sqrt(a["bbox"][2] * a["bbox"][3]) < hi:
                continue
            same = [d["bbox"] for d in found if d["category_id"] == a["category_id"]]
            if not same:
                best.append(0.0)
                continue
            iou = box_iou(
                torch.as_tensor(xywh_to_xyxy([a["bbox"]])), torch.as_tensor(xywh_to_xyxy(same))
            )
            best.append(float(iou.max()))
    b = np.asarray(best)
    return {
        "tiny": len(b),
        "found at 0.5": int((b >= 0.5).sum()),
        "found at 0.75": int((b >= 0.75).sum()),
        "best IoU median": float(np.median(b)) if len(b) else None,
    }


def table(rows: list[dict]) -> None:
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        cells = [f"{v:.3f}" if isinstance(v, float) else str(v) for v in r.values()]
        print("| " + " | ".join(cells) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--split", default="test")
    parser.add_argument("--input", action="append", required=True, help="W x H, e.g. 426x320")
    parser.add_argument("--predictions", help="detservo eval's predictions-NAME.json")
    args = parser.parse_args()
    table([reach(args.data, args.split, *map(int, s.lower().split("x"))) for s in args.input])
    if args.predictions:
        print()
        table([tiny_found(args.data, args.split, args.predictions)])


if __name__ == "__main__":
    main()
