"""``detservo data preview``: a grid of images with their boxes and class names drawn.

With a transform (an augmentation pipeline called as
``t(image=rgb, bboxes=xyxy, labels=ids)``), each image is shown before and after,
side by side.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from detservo.atomic import atomic_file
from detservo.datasets.canonical import Dataset
from detservo.datasets.draw import caption, draw_boxes, tile
from detservo.datasets.imageio import write_image


def preview_images(
    dataset: Dataset,
    split: str | None = None,
    n: int = 16,
    seed: int = 0,
    transform: Callable | None = None,
) -> np.ndarray:
    """The preview grid as an RGB array (see module doc)."""
    split_name = split or next(iter(dataset.splits))
    s = dataset[split_name]
    if len(s) == 0:
        from detservo.errors import DetservoError

        raise DetservoError(f"split '{split_name}' has no images", where=dataset.root)
    rng = np.random.default_rng(seed)
    picks = sorted(rng.choice(len(s), size=min(n, len(s)), replace=False).tolist())
    names = dataset.class_names
    cells = []
    for i in picks:
        sample = s.sample(i)
        label = sample.record["file_name"]
        cells.append(caption(draw_boxes(sample.image, sample.boxes, sample.labels, names), label))
        if transform is not None:
            out = transform(image=sample.image, bboxes=sample.boxes, labels=sample.labels)
            boxes = np.asarray(out["bboxes"], dtype=np.float64).reshape(-1, 4)
            labels = np.asarray(out["labels"], dtype=np.int64)
            cells.append(
                caption(draw_boxes(out["image"], boxes, labels, names), f"augmented: {label}")
            )
    columns = None
    if transform is not None:
        columns = 2 * max(1, round(np.sqrt(len(picks) / 2)))
    return tile(cells, columns=columns, cell=(360, 292))


def write_preview(out: str | Path, image: np.ndarray) -> Path:
    out = Path(out)
    with atomic_file(out) as tmp:
        write_image(tmp, image)
    return out
