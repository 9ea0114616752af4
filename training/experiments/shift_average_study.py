"""Does averaging a box over shifted copies of the frame make its width more accurate?

The question behind the servo's dither (``tracking.dither_px``, docs/SERVO.md section 2):
a one-stage detector's box depends on where the object falls on its anchor grid, so the
same frame shifted by a fraction of a stride gives a box with another error. For every
frame of a labelled dataset (the servo's own frames: ``servo_frames_dataset.py``) this
runs the exported model on the frame as it is, mirrored left-right, and shifted by
``(+-s, 0)`` and ``(0, +-s)`` pixels (edges repeated, :func:`detservo.servo.dither.shift_frame`),
maps the boxes back, and fuses each plain box with the same class's best-overlapping box
(IoU > 0.5) of each other view by the coordinate mean. Against each ground-truth box it
reports the best-matching (IoU >= 0.3) predicted box's width error ``w / w_true - 1``,
by class and true width: the median and 90th percentile of its magnitude, for the plain
box, the mirror fusion, the four-shift fusion and both.

    python training/experiments/shift_average_study.py --data datasets/rcll-servo-frames \
        --splits val test --shift 8 --out runs/shift-average-8.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np
from rich.progress import track

from detservo.export.runtime import OnnxModel
from detservo.servo.dither import shift_frame

WIDTH_BINS = ((0, 40), (40, 80), (80, None))  # px of the true box's width
VARIANTS = ("plain", "mirror", "shift4", "mirror+shift4")


def iou(a, b) -> float:
    x1, y1 = max(a[0], b[0]), max(a[1], b[1])
    x2, y2 = min(a[2], b[2]), min(a[3], b[3])
    inter = max(0.0, x2 - x1) * max(0.0, y2 - y1)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def views(model: OnnxModel, rgb: np.ndarray, s: int) -> dict:
    """Boxes (frame pixels, xyxy), class ids of each view, mapped back to the frame."""

    def run(img):
        d = model(np.ascontiguousarray(img))
        return list(zip(d.boxes, d.class_ids, strict=True))

    w = rgb.shape[1]
    out = {"plain": run(rgb)}
    out["mirror"] = [(np.array([w - b[2], b[1], w - b[0], b[3]]), c) for b, c in run(rgb[:, ::-1])]
    for dx, dy in ((s, 0), (-s, 0), (0, s), (0, -s)):
        back = np.array([dx, dy, dx, dy])
        out[(dx, dy)] = [(b - back, c) for b, c in run(shift_frame(rgb, dx, dy))]
    return out


def fuse(base, others):
    fused = []
    for b, c in base:
        group = [b]
        for view in others:
            match = [(iou(b, ob), ob) for ob, oc in view if oc == c]
            match = [m for m in match if m[0] > 0.5]
            if match:
                group.append(max(match, key=lambda m: m[0])[1])
        fused.append((np.mean(group, axis=0), c))
    return fused


def width_errors(data: Path, splits, model: OnnxModel, s: int) -> list[dict]:
    rows = []
    for split in splits:
        ann = json.loads((data / "annotations" / f"{split}.json").read_text())
        by_image: dict[int, list] = {}
        for a in ann["annotations"]:
            by_image.setdefault(a["image_id"], []).append(a)
        for im in track(ann["images"], description=f"{split} frames"):
            bgr = cv2.imread(str(data / "images" / im["file_name"]))
            v = views(model, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), s)
            shifts = [v[k] for k in v if isinstance(k, tuple)]
            fused = {
                "plain": v["plain"],
                "mirror": fuse(v["plain"], [v["mirror"]]),
                "shift4": fuse(v["plain"], shifts),
                "mirror+shift4": fuse(v["plain"], [v["mirror"], *shifts]),
            }
            for a in by_image.get(im["id"], []):
                x, y, w, h = a["bbox"]
                g = (x, y, x + w, y + h)
                row = {"class_id": a["category_id"], "true_width": w}
                for name, dets in fused.items():
                    best = max(
                        ((iou(g, b), b) for b, c in dets if c == a["category_id"]),
                        key=lambda m: m[0],
                        default=(0.0, None),
                    )
                    row[name] = None if best[0] < 0.3 else float((best[1][2] - best[1][0]) / w - 1)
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
