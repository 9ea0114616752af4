"""YOLO and COCO sources: layouts, name forms, and their malformed cases."""

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from detservo.datasets import load


def make_yolo(root: Path, names, list_file: bool = False) -> Path:
    rng = np.random.default_rng(0)
    for split, n in (("train", 3), ("val", 2)):
        (root / "images" / split).mkdir(parents=True)
        (root / "labels" / split).mkdir(parents=True)
        for i in range(n):
            img = rng.integers(0, 255, (60, 80, 3), dtype=np.uint8)
            cv2.imwrite(str(root / "images" / split / f"{split}{i}.png"), img)
            (root / "labels" / split / f"{split}{i}.txt").write_text(f"{i % 2} 0.5 0.5 0.25 0.5\n")
    if list_file:
        (root / "train.txt").write_text("".join(f"./images/train/train{i}.png\n" for i in range(3)))
    data = {
        "path": ".",
        "train": "train.txt" if list_file else "images/train",
        "val": "images/val",
        "names": names,
    }
    import yaml

    (root / "data.yaml").write_text(yaml.safe_dump(data))
    return root / "data.yaml"


@pytest.mark.parametrize("names", [["a", "b"], {0: "a", 1: "b"}])
@pytest.mark.parametrize("list_file", [False, True])
def test_yolo_layouts(tmp_path, cli, names, list_file):
    src = make_yolo(tmp_path / "y", names, list_file)
    r = cli("data", "import", src, "-f", "yolo", "-o", tmp_path / "ds")
    assert r.code == 0, r.err
    ds = load(tmp_path / "ds")
    assert ds.class_names == ["a", "b"]
    assert len(ds["train"]) == 3 and len(ds["val"]) == 2
    boxes, _labels = ds["train"].targets(0)
    assert np.allclose(boxes, [[30, 15, 50, 45]])  # 0.5 +- 0.125 of 80, 0.5 +- 0.25 of 60


def test_yolo_missing_label_is_background_with_warning(tmp_path, cli):
    src = make_yolo(tmp_path / "y", ["a", "b"])
    (tmp_path / "y" / "labels" / "val" / "val1.txt").unlink()
    r = cli("data", "import", src, "-f", "yolo", "-o", tmp_path / "ds")
    assert r.code == 0
    assert "missing-label-file" in r.err
    ds = load(tmp_path / "ds")
    assert ds["val"].targets(1)[0].shape == (0, 4)


def test_yolo_names_with_gap_refused(tmp_path, cli):
    src = make_yolo(tmp_path / "y", {0: "a", 2: "b"})
    r = cli("data", "import", src, "-f", "yolo", "-o", tmp_path / "ds")
    assert r.code == 1 and r.error_lines == [f"error: {src}: 'names' ids must be 0..1 without gaps"]


def make_coco(root: Path, n: int = 4) -> Path:
    (root / "imgs").mkdir(parents=True)
    rng = np.random.default_rng(1)
    images, anns = [], []
    for i in range(n):
        cv2.imwrite(
            str(root / "imgs" / f"{i}.jpg"), rng.integers(0, 255, (50, 70, 3), dtype=np.uint8)
        )
        images.append({"id": 100 + i, "file_name": f"{i}.jpg", "width": 70, "height": 50})
        anns.append(
            {
                "id": i + 1,
                "image_id": 100 + i,
                "category_id": 7 if i % 2 else 3,
                "bbox": [10, 5, 20, 30],
                "area": 600,
                "iscrowd": 0,
            }
        )
    coco = {
        "images": images,
        "annotations": anns,
        "categories": [{"id": 3, "name": "cat"}, {"id": 7, "name": "dog"}],
    }
    path = root / "instances_train.json"
    path.write_text(json.dumps(coco))
    return path


def test_coco_import_remaps_category_ids(tmp_path, cli):
    src = make_coco(tmp_path / "c")
    r = cli(
        "data",
        "import",
        src,
        "-f",
        "coco",
        "--images",
        tmp_path / "c" / "imgs",
        "-o",
        tmp_path / "ds",
    )
    assert r.code == 0, r.err
    ds = load(tmp_path / "ds")
    assert ds.class_names == ["cat", "dog"]
    assert [a["category_id"] for a in ds["train"].annotations] == [0, 1, 0, 1]
    assert ds["train"].annotations[0]["bbox"] == [10, 5, 20, 30]


def edit_coco(path: Path, fn) -> None:
    data = json.loads(path.read_text())
    fn(data)
    path.write_text(json.dumps(data))


@pytest.mark.parametrize(
    ("edit", "fragments"),
    [
        (lambda d: d["images"][2].update(id=100), ["images[2] (id 100)", "duplicate image id 100"]),
        (
            lambda d: d["images"][1].update(file_name="../1.jpg"),
            ["images[1] (id 101)", "leaves the image root"],
        ),
        (
            lambda d: d["images"][1].update(file_name="/etc/passwd"),
            ["images[1] (id 101)", "is absolute"],
        ),
        (
            lambda d: d["images"][0].update(width=71),
            ["images[0] (id 100)", "record says 71 x 50 but the image is 70 x 50"],
        ),
        (
            lambda d: d["annotations"][3].update(bbox=[10, 5, 0, 30]),
            ["annotations[3] (id 4)", "zero or negative size"],
        ),
        (
            lambda d: d["annotations"][3].update(bbox=[60, 5, 20, 30]),
            ["annotations[3] (id 4)", "extends 10.0 px past"],
        ),
        (
            lambda d: d["annotations"][0].update(category_id=99),
            ["annotations[0] (id 1)", "category_id 99"],
        ),
    ],
)
def test_coco_malformed(tmp_path, cli, edit, fragments):
    src = make_coco(tmp_path / "c")
    edit_coco(src, edit)
    out = tmp_path / "ds"
    r = cli("data", "import", src, "-f", "coco", "--images", tmp_path / "c" / "imgs", "-o", out)
    assert r.code == 1
    assert not out.exists()
    assert any(all(f in line for f in fragments) and str(src) in line for line in r.error_lines), (
        r.err
    )


def test_coco_two_files_become_splits(tmp_path, cli):
    src = make_coco(tmp_path / "c")
    data = json.loads(src.read_text())
    val = {**data, "images": data["images"][2:], "annotations": data["annotations"][2:]}
    data["images"], data["annotations"] = data["images"][:2], data["annotations"][:2]
    src.write_text(json.dumps(data))
    (tmp_path / "c" / "instances_val.json").write_text(json.dumps(val))
    r = cli(
        "data",
        "import",
        src,
        tmp_path / "c" / "instances_val.json",
        "-f",
        "coco",
        "--images",
        tmp_path / "c" / "imgs",
        "-o",
        tmp_path / "ds",
    )
    assert r.code == 0, r.err
    ds = load(tmp_path / "ds")
    assert {k: len(v) for k, v in ds.splits.items()} == {"train": 2, "val": 2}
    shutil.rmtree(tmp_path / "ds")
