"""The evaluation report: Table 1 side by side (markdown), and why the conventions disagree."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import Any

from detservo.datasets.canonical import Split
from detservo.evaluation.metrics import SIZE_BINS


def table_rows(models: list[dict[str, Any]], names: list[str]) -> list[tuple[str, list[str]]]:
    """(metric, one cell per model), darknet style first, then COCO, then other conventions."""

    def fmt(v, digits=4):
        return "-" if v is None else f"{v:.{digits}f}"

    rows: list[tuple[str, list[str]]] = []
    for t in ("0.5", "0.75"):
        rows.append(
            (f"darknet F1 @{t} (score > 0.25)", [fmt(m["darknet"][t]["f1"], 3) for m in models])
        )
        rows.append(
            (
                f"darknet P / R @{t} (score > 0.25)",
                [
                    f"{m['darknet'][t]['precision']:.3f} / {m['darknet'][t]['recall']:.3f}"
                    for m in models
                ],
            )
        )
        rows.append(
            (
                f"darknet F1 @{t} at the card's score (score > s)",
                [operating_cell(m["darknet"][t].get("operating_point")) for m in models],
            )
        )
        rows.append(
            (
                f"darknet best F1 @{t} (score >= s)",
                [
                    "-"
                    if m["darknet"][t]["best_f1"]["score"] is None
                    else f"{m['darknet'][t]['best_f1']['f1']:.3f} at s = {m['darknet'][t]['best_f1']['score']:.3f}"
                    for m in models
                ],
            )
        )
        for n in names:
            rows.append((f"darknet AP {n} @{t}", [fmt(m["darknet"][t]["ap"][n]) for m in models]))
        rows.append((f"darknet mAP @{t}", [fmt(m["darknet"][t]["map"]) for m in models]))
    for t in ("0.5", "0.75", "0.5:0.95"):
        for n in names:
            rows.append((f"COCO AP {n} @{t}", [fmt(m["coco"][t]["ap"].get(n)) for m in models]))
        rows.append((f"COCO mAP @{t}", [fmt(m["coco"][t]["map"]) for m in models]))
    for label, (lo, hi) in SIZE_BINS.items():
        span = f"{lo}-{hi} px" if hi < 1e5 else f">= {lo} px"
        rows.append(
            (
                f"COCO mAP @0.5 / @0.75, {label} boxes ({span})",
                [size_cell(m["coco"]["by_size"].get(label)) for m in models],
            )
        )
    if all("conventions" in m for m in models):
        for t in ("0.5", "0.75"):
            for style, label in (("voc11", "VOC 11-point"), ("ultralytics", "Ultralytics")):
                rows.append(
                    (f"{label} mAP @{t}", [fmt(m["conventions"][t][style]["map"]) for m in models])
                )
    if any(m.get("degenerate_boxes") for m in models):
        rows.append(
            (
                "degenerate boxes (zero width or height), scored as misses",
                [str(m.get("degenerate_boxes", 0)) for m in models],
            )
        )
    rows.append(("inferences/s (pre + model + post)", [fmt(m.get("ips"), 1) for m in models]))
    rows.append(("inferences/s (model alone)", [fmt(m.get("model_ips"), 1) for m in models]))
    rows.append(("threads", [str(m.get("threads")) for m in models]))
    return rows


def operating_cell(point: dict[str, Any] | None) -> str:
    """'F1 (P p, R r) at s = score' at the card's score floor, '-' for a model without a card."""
    if point is None:
        return "-"
    return (
        f"{point['f1']:.3f} (P {point['precision']:.3f}, R {point['recall']:.3f}) "
        f"at s = {point['score']:.3f}"
    )


def size_cell(row: dict[str, Any] | None) -> str:
    """'AP50 / AP75 (n GT)' of one size bin, '-' where the bin has no ground truth."""
    if not row or row["0.5"] is None:
        return "-"
    return f"{row['0.5']:.3f} / {row['0.75']:.3f} ({row['n_gt']} GT)"


def convention_notes(
    split: Split, predictions: Sequence[dict], names: list[str], metrics: dict[str, Any]
) -> list[str]:
    """One line per reason the darknet, COCO, VOC and Ultralytics numbers differ, with counts."""
    n = len(predictions)
    below_dk = sum(p["score"] <= 0.005 for p in predictions)
    below_ul = sum(p["score"] <= 0.001 for p in predictions)
    per_img_cls = Counter((p["image_id"], p["category_id"]) for p in predictions)
    over_100 = sum(max(0, c - 100) for c in per_img_cls.values())
    over_300 = sum(max(0, c - 300) for c in Counter(p["image_id"] for p in predictions).values())
    with_gt = {a["category_id"] for a in split.to_coco()["annotations"] if not a.get("iscrowd", 0)}
    no_gt = [c for k, c in enumerate(names) if k not in with_gt]
    dk, co = metrics["darknet"]["0.5"], metrics["coco"]["0.5"]
    lines = [
        f"score floor: darknet drops detections with score <= 0.005 ({below_dk} of {n} here), "
        f"Ultralytics <= 0.001 ({below_ul}), COCO keeps all; a longer low-score tail can only add "
        "recall, so it raises AP.",
        "IoU > vs >=: darknet needs IoU > t, COCO and Ultralytics IoU >= t; a match at exactly t "
        "counts for the latter only (rare with real-valued boxes).",
        "second chance: when the best-IoU ground truth is taken, COCO and Ultralytics try the next "
        "best unmatched one; darknet counts a false positive (crowded scenes score lower in darknet).",
        "interpolation: darknet integrates the precision envelope at every recall (all-point), "
        "COCO samples it at 101 recall points (steps up to 0.01 lost), VOC-2007 at 11 points, "
        "Ultralytics adds (0, 1) and (1, 0) and integrates a 101-point linear interpolation with the "
        "trapezoid rule.",
        f"detection cap: COCO keeps the 100 best per image and class ({over_100} detections cut "
        f"here), Ultralytics 300 per image ({over_300} cut), darknet none.",
        "class averaging: darknet's mAP averages over all classes, a class without ground truth "
        "counting 0; COCO and Ultralytics leave such classes out"
        + (f" (here: {', '.join(no_gt)})." if no_gt else " (none here)."),
        f"operating point: P/R/F1 at score > 0.25 (darknet) give F1 {dk['f1']:.3f}; "
        + (
            "no detection, so no score maximises F1."
            if dk["best_f1"]["score"] is None
            else f"the score that maximises F1 is {dk['best_f1']['score']:.4f} (F1 {dk['best_f1']['f1']:.3f}), "
            "Ultralytics' way of reporting P and R."
        ),
        f"net effect at IoU 0.5: darknet mAP {dk['map']:.4f}, COCO mAP {co['map']:.4f}"
        + (
            f", VOC-11 {metrics['conventions']['0.5']['voc11']['map']:.4f}, Ultralytics "
            f"{metrics['conventions']['0.5']['ultralytics']['map']:.4f}."
            if "conventions" in metrics
            else "."
        ),
    ]
    return lines


def int8_comparisons(models: list[dict[str, Any]]) -> list[str]:
    """For each NAME-int8 evaluated beside NAME: the mAP change and the speed-up."""
    by_name = {m["name"]: m for m in models}
    lines = []
    for m in models:
        base = by_name.get(m["name"].removesuffix("-int8")) if m["name"].endswith("-int8") else None
        if base is None:
            continue
        d50 = m["darknet"]["0.5"]["map"] - base["darknet"]["0.5"]["map"]
        c = m["coco"]["0.5:0.95"]["map"] - base["coco"]["0.5:0.95"]["map"]
        line = (
            f"{m['name']} vs {base['name']}: darknet mAP@0.5 {d50:+.4f}, COCO mAP@0.5:0.95 {c:+.4f}"
        )
        if m.get("ips") and base.get("ips"):
            line += (
                f"; speed-up x{m['ips'] / base['ips']:.2f} with pre/post, "
                f"x{m['model_ips'] / base['model_ips']:.2f} model alone"
            )
        lines.append(line)
    return lines


def markdown_report(
    title: str,
    models: list[dict[str, Any]],
    names: list[str],
    notes: dict[str, list[str]],
    files: list[str],
) -> str:
    header = "| metric | " + " | ".join(m["name"] for m in models) + " |"
    sep = "|---|" + "---:|" * len(models)
    lines = [
        f"# {title}",
        "",
        "Darknet style (the paper's Table 1) first, then COCO style (pycocotools).",
        "",
        header,
        sep,
    ]
    for label, cells in table_rows(models, names):
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("")
    for m in models:
        s = m.get("speed") or {}
        if s:
            lines.append(
                f"- {m['name']} ({m.get('kind')}, {s.get('runtime')}): {s['ips']:.1f} inferences/s with "
                f"pre/post, {s['model_ips']:.1f} model alone, batch 1, {s['threads']} threads on "
                f"{s['cpu']}, median of {s['repeats']} runs after {s['warmup']} warm-up, frame "
                f"{s['frame'][0]} x {s['frame'][1]}, load average {s['load_average_1min']:.2f}."
            )
    comparisons = int8_comparisons(models)
    if comparisons:
        lines += ["", "## INT8 against fp32", ""] + [f"- {x}" for x in comparisons]
    for name, n in notes.items():
        lines += ["", f"## Why the conventions differ ({name})", ""] + [f"- {x}" for x in n]
    if files:
        lines += ["", "## Files", ""] + [f"- `{f}`" for f in files]
    return "\n".join(lines) + "\n"
