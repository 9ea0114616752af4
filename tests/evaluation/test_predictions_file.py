"""`eval --predictions`: a bad record is one line naming the file and the record's index;
a box of zero width or height is legal detector output, scored as a miss and counted."""

from __future__ import annotations

import json

import pytest

from detservo.errors import DetservoError
from detservo.evaluation.metrics import evaluate
from detservo.evaluation.predictions import load_predictions

from .test_metrics import det, make_split


def _good(image_id=1, c=0, bbox=(10, 10, 20, 20), score=0.9) -> dict:
    return {"image_id": image_id, "category_id": c, "bbox": list(bbox), "score": score}


@pytest.mark.parametrize(
    ("field", "value", "problem"),
    [
        ("image_id", [1], "image_id must be an integer, got [1]"),
        ("image_id", True, "image_id must be an integer, got True"),
        ("category_id", True, "category_id True is not a class (0..1)"),
        (
            "bbox",
            [True, 0, 5, 5],
            "bbox must be 4 finite numbers [x, y, w, h], got [True, 0, 5, 5]",
        ),
        ("score", 5.0, "score must be a real number in [0, 1], got 5.0"),
        ("score", -1, "score must be a real number in [0, 1], got -1"),
        ("score", True, "score must be a real number in [0, 1], got True"),
        ("score", "0.5", "score must be a real number in [0, 1], got '0.5'"),
    ],
)
def test_a_bad_record_is_refused_with_its_index(tmp_path, field, value, problem):
    split = make_split([[(0, (10, 10, 30, 30))]])
    bad = _good()
    bad[field] = value
    path = tmp_path / "p.json"
    path.write_text(json.dumps([_good(), _good(score=0.5), bad]))
    with pytest.raises(DetservoError) as info:
        load_predictions(path, split, 2)
    assert str(info.value) == f"{path}: [2]: {problem}"


def test_degenerate_boxes_are_scored_as_false_positives_and_counted(tmp_path):
    """One ground truth, found by a box at 0.9; above it, a box of zero height (clipped at
    the frame's edge) and one of negative width. Both match nothing: precision at full
    recall is 1/3, under darknet's and COCO's rules alike (a negative area would be
    outside COCO's area range and silently ignored, so it is counted at zero width)."""
    split = make_split([[(0, (10, 10, 30, 30))]])
    path = tmp_path / "p.json"
    records = [
        det(1, 0, (10, 10, 30, 30), 0.9),
        _good(bbox=(10, 100, 20, 0), score=0.95),
        _good(bbox=(30, 10, -20, 20), score=0.97),
    ]
    path.write_text(json.dumps(records))
    preds = load_predictions(path, split, 2)
    assert [p["bbox"] for p in preds[1:]] == [[10.0, 100.0, 20.0, 0.0], [30.0, 10.0, 0.0, 20.0]]
    m = evaluate(split, preds, ["c0", "c1"])
    assert m["degenerate_boxes"] == 2
    assert m["darknet"]["0.5"]["ap"]["c0"] == pytest.approx(1 / 3)
    assert m["darknet"]["0.5"]["counts"] == {"tp": 1, "fp": 2, "fn": 0}
    assert m["coco"]["0.5"]["ap"]["c0"] == pytest.approx(1 / 3, abs=1e-6)


def test_eval_cli_scores_a_file_with_degenerate_boxes_and_reports_them(canonical, cli, tmp_path):
    from detservo.datasets import load

    split = load(canonical)["val"]
    preds = [_good(a["image_id"], a["category_id"], a["bbox"], 0.9) for a in split.annotations]
    x, y, w, _ = preds[0]["bbox"]
    preds.append({**preds[0], "bbox": [x, y, w, 0], "score": 0.5})
    path = tmp_path / "p.json"
    path.write_text(json.dumps(preds))
    out = tmp_path / "ev"
    r = cli("eval", "--predictions", path, "--data", canonical, "--split", "val", "--out", out)
    assert r.code == 0, r.err
    assert "p.json: 1 degenerate box (zero width or height) scored as misses" in r.out
    metrics = json.loads((out / "metrics.json").read_text())["models"][0]
    assert metrics["degenerate_boxes"] == 1
    assert metrics["darknet"]["0.5"]["counts"]["fp"] == 1
    assert (
        "| degenerate boxes (zero width or height), scored as misses | 1 |"
        in (out / "report.md").read_text()
    )
