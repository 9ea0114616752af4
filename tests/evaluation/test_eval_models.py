"""`detservo eval --model`: checkpoint and ONNX side by side, the output folder, its schema."""

import json

import cv2
import numpy as np
import pytest

from detservo.datasets.canonical import load
from detservo.export.card import card_path, read_card


def test_eval_checkpoint_and_onnx_side_by_side(exported, ssd_checkpoint, toy_ds, tmp_path, cli):
    path, _ = exported
    out = tmp_path / "ev"
    r = cli(
        "eval",
        "--model",
        ssd_checkpoint,
        "--model",
        path,
        "--data",
        toy_ds,
        "--split",
        "val",
        "--out",
        out,
        "--conventions",
        "all",
        "--no-speed",
        "--json",
    )
    assert r.code == 0, r.err
    result = json.loads(r.out)
    assert result == json.loads((out / "metrics.json").read_text())
    models = result["models"]
    assert len(models) == 2 and models[1]["name"] == "fast"
    names = load(toy_ds).class_names
    for m in models:
        assert set(m) >= {"name", "ips", "threads", "darknet", "coco", "conventions"}
        for t in ("0.5", "0.75"):
            b = m["darknet"][t]
            assert set(b["ap"]) == set(names)
            assert {"map", "precision", "recall", "f1", "avg_iou"} <= set(b)
            assert b["map"] == pytest.approx(np.mean(list(b["ap"].values())))
        assert set(m["coco"]) == {"0.5", "0.75", "0.5:0.95", "by_size"}
        n_val = len(load(toy_ds)["val"].to_coco()["annotations"])
        assert sum(b["n_gt"] for b in m["coco"]["by_size"].values()) == n_val
        assert any("score floor" in line for line in m["convention_notes"])
        best = m["darknet"]["0.5"]["best_f1"]["score"]
        expected = "no score maximises F1" if best is None else f"{best:.4f}"
        assert any(expected in line for line in m["convention_notes"])
    # (checkpoint vs ONNX detections are compared in tests/export, tie-aware: this untrained
    # model's many equal scores make its AP, a function of NMS's choices among ties, fragile)
    assert models[0]["kind"] == "checkpoint" and models[1]["kind"] == "onnx"
    # the ONNX model is scored at its card's floor as well; the checkpoint has no card
    card_floor = read_card(card_path(models[1]["path"]))["postprocess"]["score_threshold"]
    for t in ("0.5", "0.75"):
        assert models[0]["darknet"][t]["operating_point"] is None
        point = models[1]["darknet"][t]["operating_point"]
        assert point["score"] == card_floor == 0.25  # the export's default floor
        assert point["f1"] == pytest.approx(models[1]["darknet"][t]["f1"])  # the 0.25 row
    files = {p.name for p in out.iterdir()}
    assert {"metrics.json", "report.md"} <= files
    assert sum(f.startswith("predictions-") for f in files) == 2
    for f in files:
        if f.endswith(".png"):
            img = cv2.imread(str(out / f))
            assert img is not None and img.shape[0] > 100, f
    assert sum(f.startswith("confusion-") for f in files) == 2
    assert sum(f.startswith("pr-") for f in files) == 2
    report = (out / "report.md").read_text()
    assert (
        "| metric |" in report
        and "darknet mAP @0.5" in report
        and "Why the conventions differ" in report
        and f"at s = {card_floor:.3f}" in report
    )
    preds = json.loads((out / next(f for f in files if f.startswith("predictions-"))).read_text())
    assert preds and {"image_id", "category_id", "bbox", "score"} == set(preds[0])


def test_eval_predictions_file_writes_report(exported, toy_ds, tmp_path, cli):
    path, _ = exported
    r = cli(
        "eval",
        "--model",
        path,
        "--data",
        toy_ds,
        "--split",
        "val",
        "--out",
        tmp_path / "a",
        "--no-speed",
    )
    assert r.code == 0, r.err
    assert "Table 1" in r.out + r.err  # the rich table goes to the console (stderr)
    r2 = cli(
        "eval",
        "--predictions",
        tmp_path / "a" / "predictions.json",
        "--data",
        toy_ds,
        "--split",
        "val",
        "--out",
        tmp_path / "b",
        "--json",
    )
    assert r2.code == 0, r2.err
    a = json.loads((tmp_path / "a" / "metrics.json").read_text())["models"][0]
    b = json.loads(r2.out)["models"][0]
    assert a["coco"] == b["coco"]
    for t in ("0.5", "0.75"):
        # a predictions file has no card, so no operating point; all else is the same
        assert a["darknet"][t].pop("operating_point")["score"] == 0.25
        assert b["darknet"][t].pop("operating_point") is None
    assert a["darknet"] == b["darknet"]
    assert (tmp_path / "b" / "report.md").exists()


def test_eval_bad_inputs(exported, toy_ds, tmp_path, cli):
    path, _ = exported
    r = cli("eval", "--data", toy_ds, "--split", "val")
    assert r.code == 1 and "give --model" in r.err
    r = cli("eval", "--model", tmp_path / "nope.onnx", "--data", toy_ds, "--split", "val")
    assert r.code == 1 and "model not found" in r.err
    r = cli("eval", "--model", path, "--data", toy_ds, "--split", "test")
    assert r.code == 1 and "no split 'test'" in r.err
    other = tmp_path / "other"
    import shutil

    shutil.copytree(toy_ds, other)
    spec = other / "dataset.yaml"
    spec.write_text(spec.read_text().replace("name: wedge", "name: cone"))
    r = cli("eval", "--model", path, "--data", other, "--split", "val", "--no-speed")
    assert r.code == 1 and "lack the dataset's ['cone']" in r.err and len(r.error_lines) == 1
    assert str(path) in r.err


def test_a_model_of_more_classes_is_scored_on_the_dataset_classes():
    """Model classes [a, b, c] on a dataset labelling [c, a]: a -> 1, c -> 0, b dropped."""
    import numpy as np

    from detservo.evaluation.model_runners import dataset_class_map, to_coco_results
    from detservo.export.runtime import RawDetections

    mapping = dataset_class_map(["a", "b", "c"], ["c", "a"])
    assert mapping == [1, -1, 0]
    assert dataset_class_map(["a", "b"], ["a", "b"]) is None
    d = RawDetections(
        np.array([[0, 0, 10, 10], [1, 1, 5, 5], [2, 2, 8, 9.0]]),
        np.array([0, 1, 2]),
        np.array([0.9, 0.8, 0.7]),
    )
    got = to_coco_results(7, d, mapping)
    assert [(r["category_id"], r["bbox"], r["score"]) for r in got] == [
        (1, [0, 0, 10, 10], 0.9),
        (0, [2, 2, 6, 7], 0.7),
    ]
