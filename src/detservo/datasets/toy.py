"""Small generated darknet datasets for tests, benchmarks and the quick demo.

``write_toy_darknet(root, n)`` lays out the AlexeyAB structure darknet's
documentation describes (paths relative to darknet's working folder, the parent
of ``data/``)::

    root/data/obj.data      classes, train, valid, names
    root/data/obj.names
    root/data/train.txt     lines like data/obj/000001.jpg
    root/data/valid.txt
    root/data/obj/000001.jpg + 000001.txt

Each image is seeded noise on a gradient with 1-4 filled shapes whose exact
pixel boxes are the labels (class 0 discs, class 1 rectangles, class 2 triangles).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from detservo.datasets.boxes import xyxy_to_cxcywhn
from detservo.datasets.imageio import write_image

TOY_CLASSES = ("disc", "block", "wedge")


def toy_image(rng: np.random.Generator, width: int = 640, height: int = 480):
    """(rgb, boxes xyxy, labels) of one toy image."""
    yy, xx = np.mgrid[0:height, 0:width]
    base = rng.uniform(60, 180, 3)
    grad = rng.uniform(-0.08, 0.08, 2)
    img = base[None, None, :] + (xx[..., None] * grad[0] + yy[..., None] * grad[1])
    img = img + rng.normal(0, 8, img.shape)
    img = np.clip(img, 0, 255).astype(np.uint8)
    boxes, labels = [], []
    for _ in range(int(rng.integers(1, 5))):
        label = int(rng.integers(0, len(TOY_CLASSES)))
        w = int(rng.integers(24, width // 3))
        h = int(rng.integers(24, height // 3))
        x0 = int(rng.integers(0, width - w))
        y0 = int(rng.integers(0, height - h))
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        if label == 0:
            cv2.ellipse(img, ((x0 + w / 2, y0 + h / 2), (w, h), 0), colour, -1)
            mask_box = _mask_box(img, colour, x0, y0, w, h)
        elif label == 1:
            cv2.rectangle(img, (x0, y0), (x0 + w - 1, y0 + h - 1), colour, -1)
            mask_box = (x0, y0, x0 + w, y0 + h)
        else:
            pts = np.array(
                [[x0, y0 + h - 1], [x0 + w - 1, y0 + h - 1], [x0 + w // 2, y0]], np.int32
            )
            cv2.fillConvexPoly(img, pts, colour)
            mask_box = (x0, y0, x0 + w, y0 + h)
        boxes.append(mask_box)
        labels.append(label)
    return img, np.asarray(boxes, np.float64), np.asarray(labels, np.int64)


def _mask_box(img, colour, x0, y0, w, h):
    patch = img[y0 : y0 + h, x0 : x0 + w]
    ys, xs = np.nonzero(np.all(patch == np.array(colour, np.uint8), axis=2))
    if len(xs) == 0:
        return (x0, y0, x0 + w, y0 + h)
    return (x0 + xs.min(), y0 + ys.min(), x0 + xs.max() + 1, y0 + ys.max() + 1)


def write_toy_darknet(
    root: str | Path, n: int = 100, seed: int = 0, size=(640, 480), val_fraction: float = 0.2
) -> Path:
    """Write an ``n``-image darknet dataset under ``root``; returns the obj.data path."""
    root = Path(root)
    data = root / "data"
    (data / "obj").mkdir(parents=True, exist_ok=True)
    (data / "obj.names").write_text("".join(f"{c}\n" for c in TOY_CLASSES), encoding="utf-8")
    lists: dict[str, list[str]] = {"train": [], "valid": []}
    n_val = round(n * val_fraction)
    for i in range(n):
        rng = np.random.default_rng(np.random.SeedSequence([seed, i]))
        img, boxes, labels = toy_image(rng, *size)
        rel = f"data/obj/{i:06d}.jpg"
        write_image(root / rel, img)
        norm = xyxy_to_cxcywhn(boxes, *size)
        lines = "".join(
            f"{c} {v[0]:.6f} {v[1]:.6f} {v[2]:.6f} {v[3]:.6f}\n"
            for c, v in zip(labels, norm, strict=True)
        )
        (root / rel).with_suffix(".txt").write_text(lines, encoding="utf-8")
        lists["valid" if i < n_val else "train"].append(rel)
    for key, items in lists.items():
        (data / f"{key}.txt").write_text("".join(f"{p}\n" for p in items), encoding="utf-8")
    obj = data / "obj.data"
    obj.write_text(
        f"classes = {len(TOY_CLASSES)}\ntrain = data/train.txt\nvalid = data/valid.txt\n"
        "names = data/obj.names\nbackup = backup/\n",
        encoding="utf-8",
    )
    return obj
