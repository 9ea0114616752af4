"""The real-data study's transfer split: every frame of the test days in test, all others in
train, each box with its frame."""

import json
from pathlib import Path

import pytest

from tests.studies import load_study


def _coco(files, first_id):
    images = [
        {"id": first_id + k, "file_name": f, "width": 8, "height": 8} for k, f in enumerate(files)
    ]
    anns = [
        {"id": 100 + i["id"], "image_id": i["id"], "category_id": 0, "bbox": [1, 1, i["id"], 2]}
        for i in images
    ]
    return {"images": images, "annotations": anns, "categories": [{"id": 0, "name": "ball"}]}


def test_the_test_days_go_to_test_and_every_other_frame_to_train(tmp_path):
    pytest.importorskip("torch")  # the study module imports the training stack
    study = load_study("real_data_study")
    src = tmp_path / "src"
    (src / "annotations").mkdir(parents=True)
    (src / "images").mkdir()
    (src / "dataset.yaml").write_text("name: src\nclasses: [{name: ball}]\n")
    # ids clash across the source's splits on purpose: the split renumbers them
    (src / "annotations" / "train.json").write_text(
        json.dumps(_coco(["d1/r1/a.jpg", "d2/r1/b.jpg"], 1))
    )
    (src / "annotations" / "test.json").write_text(
        json.dumps(_coco(["d1/r2/c.jpg", "d3/r1/d.jpg"], 1))
    )
    dst = tmp_path / "days"
    assert study.days_split(src, dst, ["d2", "d3"]) == (2, 2)
    for name, want in (
        ("train", {"d1/r1/a.jpg", "d1/r2/c.jpg"}),
        ("test", {"d2/r1/b.jpg", "d3/r1/d.jpg"}),
    ):
        coco = json.loads((dst / "annotations" / f"{name}.json").read_text())
        files = {i["id"]: i["file_name"] for i in coco["images"]}
        assert set(files.values()) == want
        # each frame keeps its own box (its width was its source id, so a b-frame's box is 2 wide)
        widths = {files[a["image_id"]]: a["bbox"][2] for a in coco["annotations"]}
        assert widths == {f: {"a": 1, "b": 2, "c": 1, "d": 2}[Path(f).stem] for f in want}
    with pytest.raises(SystemExit, match="no such folder"):
        study.days_split(src, tmp_path / "x", ["d9"])


def test_the_table_lists_every_run_held_by_size_then_by_the_order_the_arms_first_ran():
    pytest.importorskip("torch")
    study = load_study("real_data_study")

    def run(images, arm, map50):
        return {
            "images": images,
            "arm": arm,
            "seconds": 1.0,
            "map50": map50,
            "map75": 0.0,
            "ap50": {"ball": map50},
            "ap75": {"ball": 0.0},
        }

    # runs of two invocations: 200 first, then 25 with an arm the first did not have
    held = {
        "b-200": run(200, "b", 0.2),
        "random-200": run(200, "random", 0.1),
        "b-25": run(25, "b", 0.3),
        "c-25": run(25, "c", 0.4),
    }
    results = {
        "runs": held,
        "args": {"epochs": 5},
        "epoch_images": 384,
        "images_seen": 1920,
        "batch_size": 16,
        "test_images": 70,
    }
    rows = [line.split(" | ")[:2] for line in study.table(results, ["ball"]).splitlines()[2:6]]
    assert rows == [["| 25", "b"], ["| 25", "c"], ["| 200", "b"], ["| 200", "random"]]


def test_the_arms_run_bases_first_then_random_weights_and_no_base_leaves_only_random():
    pytest.importorskip("torch")
    study = load_study("real_data_study")
    assert study.arms(["a=x.onnx", "b=y.onnx"], False, False) == {
        "a": Path("x.onnx"),
        "b": Path("y.onnx"),
        "random": None,
    }
    assert study.arms(None, False, True) == {"random": None}
    assert list(study.arms(None, True, False)) == ["base"]  # the shipped SSDlite
    for bad in ((["a=x.onnx"], False, True), (None, True, True)):
        with pytest.raises(SystemExit, match="--no-base"):
            study.arms(*bad)
    with pytest.raises(SystemExit, match="NAME=MODEL"):
        study.arms(["random=x.onnx"], False, False)
