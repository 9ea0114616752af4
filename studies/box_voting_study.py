"""Which box-voting IoU should an exported SSD's card carry?

NMS keeps the best-scoring box of each cluster of candidates; box voting
(``detservo.export.runtime.box_voting``) replaces it by the score-weighted mean of the
candidates of its class overlapping it by IoU >= t. This script scores one exported
model on one split, darknet-style mAP at IoU 0.5 and 0.75 and COCO mAP@0.5:0.95, without
voting and at each t in ``--ious``; choose t on a validation split, then export with
``detservo export CHECKPOINT --out M.onnx --box-voting T``.

    python studies/box_voting_study.py --model runs/arm-control/export/control.onnx \
        --data datasets/arms-train --split val --out runs/box-voting.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from detservo.datasets.canonical import load
from detservo.evaluation.metrics import evaluate
from detservo.evaluation.model_runners import load_runner, predict_split


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True, type=Path, help="an exported SSD (.onnx)")
    ap.add_argument("--data", required=True, type=Path, help="a canonical dataset")
    ap.add_argument("--split", default="val")
    ap.add_argument("--ious", type=float, nargs="+", default=[0.5, 0.6, 0.7, 0.8])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, help="JSON of the rows")
    args = ap.parse_args()

    dataset = load(args.data)
    split = dataset[args.split]
    runner = load_runner(args.model, threads=args.threads)
    if runner.kind != "onnx" or runner.model.graph != "ssd-raw":
        raise SystemExit(f"{args.model}: box voting applies to exported SSD models only")
    rows = []
    for iou in [None, *args.ious]:
        runner.model.box_voting_iou = iou
        metrics = evaluate(split, predict_split(runner, split), dataset.class_names)
        rows.append(
            {
                "voting_iou": iou,
                "map50": metrics["darknet"]["0.5"]["map"],
                "map75": metrics["darknet"]["0.75"]["map"],
                "coco_map": metrics["coco"]["0.5:0.95"]["map"],
            }
        )
    print(f"{args.model} on {args.data} {args.split} ({len(split)} images)")
    print("voting IoU | mAP@0.5 | mAP@0.75 | COCO mAP@0.5:0.95")
    for r in rows:
        name = "off" if r["voting_iou"] is None else f"{r['voting_iou']:.2f}"
        print(f"{name:>10} | {r['map50']:.4f} | {r['map75']:.4f} | {r['coco_map']:.4f}")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(rows, indent=2), encoding="utf-8")


if __name__ == "__main__":
    main()
