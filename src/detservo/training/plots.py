"""Run-directory pictures: loss and mAP curves, sample predictions."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from detservo.atomic import atomic_file
from detservo.datasets.boxes import xywh_to_xyxy
from detservo.datasets.canonical import Split
from detservo.datasets.draw import caption, draw_boxes, tile
from detservo.datasets.imageio import write_image


def plot_curves(history: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [h["epoch"] for h in history]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    a.plot(epochs, [h["loss"] for h in history], marker="o")
    a.set_xlabel("epoch")
    a.set_ylabel("training loss (mean per step)")
    a.grid(alpha=0.3)
    for key, label in (("map50", "mAP@0.5 (darknet)"), ("map75", "mAP@0.75 (darknet)")):
        b.plot(epochs, [h.get(key, np.nan) for h in history], marker="o", label=label)
    b.set_xlabel("epoch")
    b.set_ylabel("validation mAP")
    b.set_ylim(0, 1)
    b.grid(alpha=0.3)
    b.legend()
    fig.tight_layout()
    with atomic_file(out) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def plot_samples(
    split: Split,
    predictions: list[dict],
    names: list[str],
    out: Path,
    n: int = 8,
    min_score: float = 0.3,
) -> None:
    by_image: dict[int, list[dict]] = {}
    for p in predictions:
        if p["score"] >= min_score:
            by_image.setdefault(p["image_id"], []).append(p)
    cells = []
    for i in range(min(n, len(split))):
        rec = split.images[i]
        dets = by_image.get(rec["id"], [])
        boxes = xywh_to_xyxy([d["bbox"] for d in dets])
        img = draw_boxes(
            split.read_image(i),
            boxes,
            [d["category_id"] for d in dets],
            names,
            [d["score"] for d in dets],
        )
        cells.append(caption(img, f"{rec['file_name']}: {len(dets)} detections >= {min_score}"))
    if cells:
        with atomic_file(out) as tmp:
            write_image(tmp, tile(cells, cell=(360, 292)))
