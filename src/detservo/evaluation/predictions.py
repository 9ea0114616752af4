"""Reading detections in the COCO results format, with one-line errors per bad record.

A results file is a JSON list of ``{"image_id", "category_id", "bbox": [x, y, w, h],
"score"}`` (pixels of the original image), what pycocotools, darknet's
``-json`` output converted to COCO ids, and most detectors write.

Each record is checked: ``image_id`` an image of the split, ``category_id`` a class id
(an integer; ``true`` is not one), ``bbox`` 4 finite numbers, ``score`` a real number in
[0, 1] (``true`` is not a number); a bad record is one
:class:`~detservo.errors.DetservoError` naming the file and the record's index.

A box of zero or negative width or height (a detector's box clipped at the frame's
edge, say) is legal output: it is kept, with the negative side set to 0, so that it
overlaps nothing and is scored as a false positive under every convention; the
evaluation counts such boxes (:func:`count_degenerate`). Ground truth refuses them
(:mod:`detservo.datasets.validate`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from detservo.config import parse_json
from detservo.datasets.canonical import Split
from detservo.datasets.checks import is_four_numbers, is_int, is_number
from detservo.errors import DetservoError


def load_predictions(path: str | Path, split: Split, n_classes: int) -> list[dict]:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DetservoError("predictions file not found", where=path) from None
    except UnicodeDecodeError as exc:
        raise DetservoError(f"not a JSON file: {exc}", where=path) from None
    data = parse_json(text, path)
    if not isinstance(data, list):
        raise DetservoError("expected a JSON list of detections (COCO results format)", where=path)
    image_ids = {r["id"] for r in split.images}
    out = []
    for k, p in enumerate(data):
        where = f"{path}: [{k}]"
        if not isinstance(p, dict) or not {"image_id", "category_id", "bbox", "score"} <= p.keys():
            raise DetservoError(
                "a detection needs image_id, category_id, bbox and score", where=where
            )
        image_id = p["image_id"]
        if not is_int(image_id):
            raise DetservoError(f"image_id must be an integer, got {_short(image_id)}", where=where)
        if image_id not in image_ids:
            raise DetservoError(
                f"image_id {image_id!r} is not an image of split '{split.name}'", where=where
            )
        category = p["category_id"]
        if not is_int(category) or not 0 <= category < n_classes:
            raise DetservoError(
                f"category_id {_short(category)} is not a class (0..{n_classes - 1})", where=where
            )
        bbox, score = p["bbox"], p["score"]
        if not (is_four_numbers(bbox) and all(map(math.isfinite, bbox))):
            raise DetservoError(
                f"bbox must be 4 finite numbers [x, y, w, h], got {_short(bbox)}", where=where
            )
        if not (is_number(score) and 0.0 <= score <= 1.0):  # NaN fails the range
            raise DetservoError(
                f"score must be a real number in [0, 1], got {_short(score)}", where=where
            )
        x, y, w, h = (float(v) for v in bbox)
        out.append(
            {
                "image_id": image_id,
                "category_id": category,
                "bbox": [x, y, max(w, 0.0), max(h, 0.0)],
                "score": float(score),
            }
        )
    return out


def count_degenerate(predictions: Sequence[dict]) -> int:
    """Detections whose box has zero (or negative) width or height."""
    return sum(1 for p in predictions if p["bbox"][2] <= 0 or p["bbox"][3] <= 0)


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
