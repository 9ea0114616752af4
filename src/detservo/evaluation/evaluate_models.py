"""``detservo eval``: score one or more models (or a predictions file) on a split, write the report.

Output folder: ``metrics.json`` (the eval JSON of docs/ARCHITECTURE.md), ``report.md``,
predictions in the COCO results format (``predictions.json``, or ``predictions-NAME.json``
per model when there are several), ``pr-NAME-iou50.png`` and ``confusion-NAME.png``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from detservo.datasets.canonical import Split
from detservo.errors import DetservoError
from detservo.evaluation.ap import ap_all_point
from detservo.evaluation.confusion import confusion_matrix
from detservo.evaluation.matching import DARKNET, precision_recall
from detservo.evaluation.metrics import REPORT_SCORE, _match_all, evaluate, group_by_class


def safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name)


def pr_curves(split: Split, predictions: list[dict], names: list[str], iou: float = 0.5):
    gt, dets = group_by_class(split, predictions, len(names))
    curves = {}
    for name, m in zip(names, _match_all(gt, dets, iou, DARKNET), strict=True):
        p, r = precision_recall(m)
        curves[name] = (p, r, ap_all_point(p, r))
    return curves


def write_outputs(
    out: Path, split: Split, entries: list[dict[str, Any]], names: list[str], title: str, notes
) -> list[str]:
    from detservo.atomic import atomic_file
    from detservo.evaluation.plots import plot_confusion, plot_pr_curves
    from detservo.evaluation.report import markdown_report

    out.mkdir(parents=True, exist_ok=True)
    files = []
    single = len(entries) == 1
    for e in entries:
        stem = safe_name(e["metrics"]["name"])
        pred_name = "predictions.json" if single else f"predictions-{stem}.json"
        with atomic_file(out / pred_name) as tmp:
            tmp.write_text(json.dumps(e["predictions"]), encoding="utf-8")
        pr = f"pr-{stem}-iou50.png"
        plot_pr_curves(
            pr_curves(split, e["predictions"], names),
            f"{e['metrics']['name']}: PR at IoU 0.5 (darknet matches)",
            out / pr,
        )
        cm = confusion_matrix(split, e["predictions"], len(names), REPORT_SCORE, 0.5)
        cmf = f"confusion-{stem}.png"
        plot_confusion(
            cm, names, f"{e['metrics']['name']}: score > {REPORT_SCORE}, IoU > 0.5", out / cmf
        )
        e["metrics"]["confusion"] = {
            "rows": [*names, "background"],
            "cols": [*names, "missed"],
            "counts": cm.tolist(),
        }
        files += [pred_name, pr, cmf]
    files += ["metrics.json", "report.md"]
    models = [e["metrics"] for e in entries]
    with atomic_file(out / "report.md") as tmp:
        tmp.write_text(markdown_report(title, models, names, notes, files), encoding="utf-8")
    with atomic_file(out / "metrics.json") as tmp:
        tmp.write_text(json.dumps({"models": models}, indent=2), encoding="utf-8")
    return files


def evaluate_models(
    models: list[Path],
    data: Path,
    split_name: str = "test",
    out: Path | None = None,
    conventions: bool = False,
    threads: int | None = None,
    repeats: int = 50,
    measure_speed: bool = True,
) -> dict[str, Any]:
    """Run each model on the split, score it, time it; write the output folder if ``out``."""
    from detservo.datasets.canonical import load
    from detservo.evaluation.model_runners import dataset_class_map, load_runner, predict_split
    from detservo.evaluation.speed import measure_ips

    ds = load(data)
    split = _split(ds, split_name, data)
    names = ds.class_names
    entries = []
    seen = set()
    for path in models:
        runner = load_runner(path, threads)
        class_map = dataset_class_map(runner.class_names, names, where=path)
        name = runner.name
        while name in seen:
            name += "'"
        seen.add(name)
        preds = predict_split(runner, split, class_map)
        metrics = evaluate(split, preds, names, conventions, runner.operating_score)
        speed = None
        if measure_speed and len(split):
            speed = measure_ips(runner, split.read_image(0), repeats=repeats)
        entries.append(
            {
                "predictions": preds,
                "metrics": {
                    "name": name,
                    "path": str(path),
                    "kind": runner.kind,
                    "model_name": runner.model_name,
                    "ips": speed["ips"] if speed else None,
                    "model_ips": speed["model_ips"] if speed else None,
                    "threads": runner.threads,
                    "speed": speed,
                    **metrics,
                },
            }
        )
    return _finish(entries, split, names, data, split_name, out, conventions)


def card_eval_figures(m: dict[str, Any], data: Path, split_name: str) -> dict[str, Any]:
    """The summary an ONNX model's card keeps: Table 1's numbers and the speed."""
    dk, co = m["darknet"], m["coco"]
    s = m.get("speed") or {}
    return {
        "dataset": str(data),
        "split": split_name,
        "darknet": {
            t: {k: dk[t][k] for k in ("ap", "map", "precision", "recall", "f1", "operating_point")}
            for t in ("0.5", "0.75")
        },
        "coco": {t: co[t]["map"] for t in ("0.5", "0.75", "0.5:0.95")},
        "ips": s.get("ips"),
        "model_ips": s.get("model_ips"),
        "threads": s.get("threads"),
        "cpu": s.get("cpu"),
    }


def write_card_figures(result: dict[str, Any], data: Path, split_name: str) -> list[Path]:
    """Put each evaluated ONNX model's figures into its card (``eval``); returns the cards."""
    from detservo.export.card import card_path, read_card, write_card

    written = []
    for m in result["models"]:
        if m.get("kind") != "onnx":
            continue
        path = card_path(m["path"])
        card = read_card(path)
        card["eval"] = card_eval_figures(m, data, split_name)
        write_card(path, card)
        written.append(path)
    return written


def evaluate_predictions_file(
    predictions: Path,
    data: Path,
    split_name: str = "test",
    out: Path | None = None,
    conventions: bool = False,
) -> dict[str, Any]:
    from detservo.datasets.canonical import load
    from detservo.evaluation.predictions import load_predictions

    ds = load(data)
    split = _split(ds, split_name, data)
    names = ds.class_names
    preds = load_predictions(predictions, split, len(names))
    metrics = evaluate(split, preds, names, conventions)
    entry = {
        "predictions": preds,
        "metrics": {
            "name": predictions.name,
            "path": str(predictions),
            "kind": "predictions",
            "ips": None,
            "threads": None,
            **metrics,
        },
    }
    return _finish([entry], split, names, data, split_name, out, conventions)


def _split(ds, name: str, data: Path) -> Split:
    if name not in ds.splits:
        raise DetservoError(f"no split '{name}' (splits: {', '.join(ds.splits)})", where=data)
    return ds[name]


def _finish(entries, split, names, data, split_name, out, conventions) -> dict[str, Any]:
    from detservo.evaluation.report import convention_notes

    notes = {}
    if conventions:
        notes = {
            e["metrics"]["name"]: convention_notes(split, e["predictions"], names, e["metrics"])
            for e in entries
        }
        for e in entries:
            e["metrics"]["convention_notes"] = notes[e["metrics"]["name"]]
    if out is not None:
        write_outputs(
            Path(out), split, entries, names, f"Evaluation on {data} [{split_name}]", notes
        )
    else:
        for e in entries:
            cm = confusion_matrix(split, e["predictions"], len(names), REPORT_SCORE, 0.5)
            e["metrics"]["confusion"] = {
                "rows": [*names, "background"],
                "cols": [*names, "missed"],
                "counts": cm.tolist(),
            }
    return {
        "models": [e["metrics"] for e in entries],
        "predictions": [e["predictions"] for e in entries],
    }
