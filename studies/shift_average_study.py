"""Does averaging a box over shifted copies of the frame make its width more accurate?

The question behind the servo's dither (``tracking.dither_px``, docs/SERVO.md section 2):
a one-stage detector's box depends on where the object falls on its anchor grid, so the
same frame shifted by a fraction of a stride gives a box with another error. For every
frame of a labelled dataset (the servo's own frames, as
``detservo data servo-frames`` writes them) this runs the exported
model on the frame as it is, mirrored left-right, and shifted by ``(+-s, 0)`` and
``(0, +-s)`` pixels (edges repeated, :func:`detservo.servo.dither.shift_frame`), maps the
boxes back, and fuses each plain box with the same class's best-overlapping box
(IoU > 0.5) of each other view by the coordinate mean. Against each ground-truth box it
reports the best-matching (IoU >= 0.3) predicted box's width error ``w / w_true - 1``,
by class and true width: the median and 90th percentile of its magnitude, for the plain
box, the mirror fusion, the four-shift fusion and both.

    python studies/shift_average_study.py --data datasets/rcll-servo-frames \
        --splits val test --shift 8 --out runs/shift-average-8.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from detservo.datasets.imageio import read_rgb
from detservo.export.runtime import OnnxModel, box_iou_one
from detservo.progress import track
from detservo.servo.dither import DITHER_PATTERN, dither_offset, shift_frame
from detservo.sim.calibrate import best_match

WIDTH_BINS = ((0, 40), (40, 80), (80, None))  # px of the true box's width
VARIANTS = ("plain", "mirror", "shift4", "mirror+shift4")


def views(model: OnnxModel, rgb: np.ndarray, s: int) -> dict:
    """``(boxes (N, 4) xyxy, class ids (N,))`` of each view, mapped back to the frame's
    pixels: "plain", "mirror", and the servo's dither offsets other than the centre."""
    w = rgb.shape[1]
    d = model(rgb)
    out = {"plain": (d.boxes, d.class_ids)}
    d = model(np.ascontiguousarray(rgb[:, ::-1]))
    out["mirror"] = (
        np.c_[w - d.boxes[:, 2], d.boxes[:, 1], w - d.boxes[:, 0], d.boxes[:, 3]],
        d.class_ids,
    )
    for k in range(1, len(DITHER_PATTERN)):
        dx, dy = dither_offset(k, s)
        d = model(shift_frame(rgb, dx, dy))
        out[(dx, dy)] = (d.boxes - np.array([dx, dy, dx, dy]), d.class_ids)
    return out


def fuse(base, others):
    """Each base box averaged (coordinate mean) with the same class's best-overlapping
    box (IoU > 0.5) of each other view."""
    boxes, class_ids = base
    fused = []
    for b, c in zip(boxes, class_ids, strict=True):
        group = [b]
        for view_boxes, view_ids in others:
            cand = view_boxes[view_ids == c]
            if len(cand):
                ious = box_iou_one(b, cand)
                if ious.max() > 0.5:
                    group.append(cand[int(np.argmax(ious))])
        fused.append(np.mean(group, axis=0))
    return np.array(fused).reshape(-1, 4), class_ids


def width_errors(data: Path, splits, model: OnnxModel, s: int) -> list[dict]:
    rows = []
    for split in splits:
        ann = json.loads((data / "annotations" / f"{split}.json").read_text())
        by_image: dict[int, list] = {}
        for a in ann["annotations"]:
            by_image.setdefault(a["image_id"], []).append(a)
        for im in track(ann["images"], f"{split} frames"):
            v = views(model, read_rgb(data / "images" / im["file_name"]), s)
            shifts = [v[k] for k in v if isinstance(k, tuple)]
            fused = {
                "plain": v["plain"],
                "mirror": fuse(v["plain"], [v["mirror"]]),
                "shift4": fuse(v["plain"], shifts),
                "mirror+shift4": fuse(v["plain"], [v["mirror"], *shifts]),
            }
            for a in by_image.get(im["id"], []):
                x, y, w, h = a["bbox"]
                row = {"class_id": a["category_id"], "true_width": w}
                for name, (boxes, class_ids) in fused.items():
                    b = best_match(boxes, class_ids, (x, y, x + w, y + h), a["category_id"])
                    row[name] = None if b is None else float((b[2] - b[0]) / w - 1)
                rows.append(row)
    return rows


def summary(rows, class_names) -> list[dict]:
    out = []
    for cid, name in enumerate(class_names):
        for lo, hi in WIDTH_BINS:
            sel = [
                r
                for r in rows
                if r["class_id"] == cid
                and r["true_width"] >= lo
                and (hi is None or r["true_width"] < hi)
            ]
            if not sel:
                continue
            rec = {"class": name, "true_width_px": [lo, hi], "boxes": len(sel)}
            for v in VARIANTS:
                e = np.abs([r[v] for r in sel if r[v] is not None])
                rec[v] = {
                    "found": int(e.size),
                    "median_abs_width_error": float(np.median(e)) if e.size else None,
                    "p90_abs_width_error": float(np.percentile(e, 90)) if e.size else None,
                }
            out.append(rec)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("datasets/rcll-servo-frames"))
    ap.add_argument("--splits", nargs="+", default=["val", "test"])
    ap.add_argument("--model", type=Path, default=Path("export/ssdlite-rcll.onnx"))
    ap.add_argument("--shift", type=int, default=8, help="shift in pixels of the frame")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    model = OnnxModel(args.model, threads=args.threads)
    rows = width_errors(args.data, args.splits, model, args.shift)
    table = summary(rows, [c["name"] for c in model.classes])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"shift_px": args.shift, "summary": table}, indent=1))
    for rec in table:
        cells = "  ".join(
            f"{v} {100 * rec[v]['median_abs_width_error']:.2f}/{100 * rec[v]['p90_abs_width_error']:.2f}%"
            for v in VARIANTS
            if rec[v]["found"]
        )
        lo, hi = rec["true_width_px"]
        print(f"{rec['class']:10s} w {lo}-{hi or 'up'} px, {rec['boxes']} boxes: {cells}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
