"""Reading detections in the COCO results format, with one-line errors per bad record.

A results file is a JSON list of ``{"image_id", "category_id", "bbox": [x, y, w, h],
"score"}`` (pixels of the original image), what pycocotools, darknet's
``-json`` output converted to COCO ids, and most detectors write.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from detservo.datasets.canonical import Split
from detservo.datasets.checks import is_four_numbers
from detservo.errors import DetservoError


def load_predictions(path: str | Path, split: Split, n_classes: int) -> list[dict]:
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DetservoError("predictions file not found", where=path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DetservoError(f"not a JSON file: {exc}", where=path) from None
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
        if p["image_id"] not in image_ids:
            raise DetservoError(
                f"image_id {p['image_id']!r} is not an image of split '{split.name}'", where=where
            )
        if not isinstance(p["category_id"], int) or not 0 <= p["category_id"] < n_classes:
            raise DetservoError(
                f"category_id {p['category_id']!r} is not a class (0..{n_classes - 1})", where=where
            )
        bbox, score = p["bbox"], p["score"]
        if not (is_four_numbers(bbox) and all(math.isfinite(v) for v in bbox)):
            raise DetservoError(
                f"bbox must be 4 finite numbers [x, y, w, h], got {bbox!r}", where=where
            )
        if bbox[2] <= 0 or bbox[3] <= 0:
            raise DetservoError(f"bbox has zero or negative size {bbox!r}", where=where)
        if not (isinstance(score, (int, float)) and math.isfinite(score)):
            raise DetservoError(f"score must be a finite number, got {score!r}", where=where)
        out.append(
            {
                "image_id": p["image_id"],
                "category_id": p["category_id"],
                "bbox": [float(v) for v in bbox],
                "score": float(score),
            }
        )
    return out
