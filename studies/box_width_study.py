"""How precise are an exported model's box widths, and would re-detecting in a zoomed crop
make them more precise?

The servo's depth comes from the box width: for an object of width W seen w pixels
wide by a camera of focal length f, ``z = f W / w``, so a relative width error e is a
relative depth error of about -e (4 % of 350 mm is 14 mm; a pick allows 10 mm). For
every labelled box of a split (workpiece and conveyor, GT width in ``--sizes`` bins)
this script finds the model's best-overlapping box of the same class (IoU > 0.3, score
at the card's threshold) on

- ``full``: the whole frame, as the servo runs the model;
- ``zoom``: a square crop around the true box, ``max(160, 3 x its larger side)`` pixels
  (clamped to the frame), resized to the model's input like a frame: about twice the
  model-input pixels per object pixel for a 320-input model on a 640 x 480 frame.

and reports ``found``, the fraction of true boxes with such a match (what the servo's
tracker sees in one frame), and over those the ratio r = predicted width / true width:
median (bias), 10th-90th percentile (spread) and median |r - 1| (the typical depth
error, relative).

    python studies/box_width_study.py --model export/ssdlite-rcll.onnx \
        --data datasets/rcll-synth --split test --limit 400
    python studies/box_width_study.py --classes slide --sizes 64 256
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from detservo.datasets.imageio import read_rgb
from detservo.export.runtime import load_onnx_model
from detservo.sim.calibrate import best_match


def zoom_crop(frame, box, min_side=160, factor=3.0):
    """A square crop ``max(min_side, factor x larger box side)`` around ``box``, in the frame;
    returns the crop and its top-left corner."""
    H, W = frame.shape[:2]
    x1, y1, x2, y2 = box
    s = int(min(max(min_side, factor * max(x2 - x1, y2 - y1)), H, W))
    x0 = int(np.clip((x1 + x2) / 2 - s / 2, 0, W - s))
    y0 = int(np.clip((y1 + y2) / 2 - s / 2, 0, H - s))
    return np.ascontiguousarray(frame[y0 : y0 + s, x0 : x0 + s]), (x0, y0)


def summary(ratios) -> dict:
    r = np.asarray([x for x in ratios if np.isfinite(x)])
    found = round(len(r) / len(ratios), 3) if len(ratios) else 0.0
    if not len(r):
        return {"n": 0, "found": found}
    p10, p90 = np.percentile(r, [10, 90])
    return {
        "n": len(r),
        "found": found,
        "median": round(float(np.median(r)), 3),
        "p10": round(float(p10), 3),
        "p90": round(float(p90), 3),
        "median_abs_error": round(float(np.median(np.abs(r - 1))), 3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="export/ssdlite-rcll.onnx")
    ap.add_argument("--data", default="datasets/rcll-synth")
    ap.add_argument("--split", default="test")
    ap.add_argument("--limit", type=int, default=400, help="boxes to study")
    ap.add_argument("--sizes", type=float, nargs="+", default=[32, 64, 128])
    ap.add_argument("--classes", nargs="+", default=["workpiece", "conveyor"])
    ap.add_argument("--out", type=Path, default=None, help="write the summary as JSON")
    args = ap.parse_args()

    model = load_onnx_model(args.model, threads=1)
    coco = json.loads((Path(args.data) / "annotations" / f"{args.split}.json").read_text())
    names = {c["id"]: c["name"] for c in coco["categories"]}
    images = {i["id"]: i for i in coco["images"]}
    ratios = defaultdict(lambda: {"full": [], "zoom": []})
    studied, frame_id = 0, None
    for ann in coco["annotations"]:
        x, y, w, h = ann["bbox"]
        size = next(
            (
                f"{lo:g}-{hi:g}"
                for lo, hi in zip(args.sizes[:-1], args.sizes[1:], strict=True)
                if lo <= w < hi
            ),
            None,
        )
        if size is None or names[ann["category_id"]] not in args.classes:
            continue
        if ann["image_id"] != frame_id:  # an image's boxes are consecutive: read, detect once
            frame_id = ann["image_id"]
            frame = read_rgb(Path(args.data) / "images" / images[frame_id]["file_name"])
            full = model(frame)
        true_box = (x, y, x + w, y + h)
        key = f"{names[ann['category_id']]} {size} px"
        crop, (x0, y0) = zoom_crop(frame, true_box)
        zoom = model(crop)
        zoom_boxes = zoom.boxes + np.array([x0, y0, x0, y0])
        for arm, boxes, ids in (
            ("full", full.boxes, full.class_ids),
            ("zoom", zoom_boxes, zoom.class_ids),
        ):
            b = best_match(boxes, ids, true_box, ann["category_id"])
            ratios[key][arm].append(np.nan if b is None else (b[2] - b[0]) / w)
        studied += 1
        if studied >= args.limit:
            break
    result = {k: {arm: summary(v) for arm, v in arms.items()} for k, arms in sorted(ratios.items())}
    for k, arms in result.items():
        for arm, s in arms.items():
            print(f"{k:22s} {arm:4s} " + " ".join(f"{a} {b}" for a, b in s.items()))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(
            json.dumps({"model": args.model, "split": args.split, "width_ratio": result}, indent=2)
        )


if __name__ == "__main__":
    main()
