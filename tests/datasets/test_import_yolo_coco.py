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


def refuse(cli, src, fmt, out, *extra) -> list[str]:
    """The import fails with exit code 1, writes nothing, and prints no traceback."""
    r = cli("data", "import", src, "-f", fmt, "-o", out, *extra)
    assert r.code == 1, r.err
    assert not out.exists() and not list(out.parent.glob(f".{out.name}.tmp-*"))
    assert "Traceback" not in r.err
    return r.error_lines


@pytest.mark.parametrize(
    ("edit", "problem"),
    [
        (lambda d: d.update(nc="three"), "nc must be an integer, got 'three'"),
        (lambda d: d.update(nc=True), "nc must be an integer, got True"),
        (lambda d: d.update(path=["a", "b"]), "'path' must be a folder (a string), got ['a', 'b']"),
        (lambda d: d.update(val={"x": 1}), "'val' must be a path or a list of paths, got {'x': 1}"),
        (lambda d: d.update(names=["a", "a"]), "class name 'a' is given twice (classes 0 and 1)"),
        (
            lambda d: d.update(names={0: "a", 1: "a"}),
            "class name 'a' is given twice (classes 0 and 1)",
        ),
        (lambda d: d.update(names={0: "a", 1: [2]}), "'names' entry 1: [2] is not a name"),
        (lambda d: d.update(names=["a", " b"]), "class name ' b' (class 1) is empty"),
    ],
)
def test_yolo_malformed_data_yaml(tmp_path, cli, edit, problem):
    import yaml

    src = make_yolo(tmp_path / "y", ["a", "b"])
    data = yaml.safe_load(src.read_text())
    edit(data)
    src.write_text(yaml.safe_dump(data))
    lines = refuse(cli, src, "yolo", tmp_path / "ds")
    assert lines[0].startswith(f"error: {src}: {problem}"), lines


def test_yolo_data_yaml_nested_too_deeply(tmp_path, cli):
    src = make_yolo(tmp_path / "y", ["a", "b"])
    src.write_text("[" * 100_000)
    lines = refuse(cli, src, "yolo", tmp_path / "ds")
    assert lines == [f"error: {src}:1: invalid YAML: nested deeper than 100 levels"]


def tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def test_yolo_export_import_is_a_fixed_point(tmp_path, cli):
    src = make_yolo(tmp_path / "y", ["a", "b"])
    assert cli("data", "import", src, "-f", "yolo", "-o", tmp_path / "ds0").code == 0
    names = {
        s: [r["file_name"] for r in v.images] for s, v in load(tmp_path / "ds0").splits.items()
    }
    assert names == {
        "train": [f"train/train{i}.png" for i in range(3)],
        "val": ["val/val0.png", "val/val1.png"],
    }
    for k in (1, 2):
        assert (
            cli(
                "data", "export", tmp_path / f"ds{k - 1}", "-f", "yolo", "-o", tmp_path / f"y{k}"
            ).code
            == 0
        )
        r = cli("data", "import", tmp_path / f"y{k}", "-f", "yolo", "-o", tmp_path / f"ds{k}")
        assert r.code == 0, r.err
        again = load(tmp_path / f"ds{k}")
        assert {s: [r["file_name"] for r in v.images] for s, v in again.splits.items()} == names
    first, second = tree(tmp_path / "y1"), tree(tmp_path / "y2")
    assert first == second
    assert sorted(p for p in first if p.startswith("images/")) == [
        *(f"images/train/train{i}.png" for i in range(3)),
        "images/val/val0.png",
        "images/val/val1.png",
    ]


def import_coco(cli, src: Path, out: Path, *extra):
    return cli(
        "data", "import", src, "-f", "coco", "--images", src.parent / "imgs", "-o", out, *extra
    )


@pytest.mark.parametrize(
    ("edit", "record", "problem"),
    [
        (
            lambda d: d["categories"].append({"id": 9, "name": "cat"}),
            "categories[2]",
            "category name 'cat' is already used by id 3",
        ),
        (
            lambda d: d["categories"][1].update(id=[7]),
            "categories[1]",
            "category needs an integer 'id' and a string 'name', got {'id': [7], 'name': 'dog'}",
        ),
        (
            lambda d: d["categories"][1].update(id=True),
            "categories[1]",
            "category needs an integer 'id' and a string 'name', got {'id': True, 'name': 'dog'}",
        ),
        (
            lambda d: d["images"][1].update(id=[101]),
            "images[1]",
            "image record needs an integer 'id', got [101]",
        ),
        (
            lambda d: d["images"][1].update(id=True),
            "images[1]",
            "image record needs an integer 'id', got True",
        ),
        (
            lambda d: d["annotations"][1].update(id=[2]),
            "annotations[1]",
            "annotation needs an integer 'id', got [2]",
        ),
        (
            lambda d: d["annotations"][1].update(image_id=[101]),
            "annotations[1] (id 2)",
            "image_id [101] is not an integer",
        ),
    ],
)
def test_coco_malformed_structure_refuses_the_file(tmp_path, cli, edit, record, problem):
    src = make_coco(tmp_path / "c")
    edit_coco(src, edit)
    lines = refuse(cli, src, "coco", tmp_path / "ds", "--images", tmp_path / "c" / "imgs")
    assert lines == [f"error: {src}: {record}: {problem}"]


@pytest.mark.parametrize(
    ("edit", "problem"),
    [
        (lambda d: d["annotations"][1].update(iscrowd="yes"), "iscrowd must be 0 or 1, got 'yes'"),
        (lambda d: d["annotations"][1].update(iscrowd=True), "iscrowd must be 0 or 1, got True"),
        (
            lambda d: d["annotations"][1].update(bbox=[True, 5, 20, 30]),
            "bbox must be 4 numbers [x, y, w, h], got [True, 5, 20, 30]",
        ),
        (
            lambda d: d["annotations"][1].update(category_id=True),
            "category_id True is not an integer",
        ),
        (
            lambda d: d["annotations"][1].update(category_id=[7]),
            "category_id [7] is not an integer",
        ),
        (lambda d: d["images"][1].update(width="70"), "width '70': not a positive integer"),
    ],
)
def test_coco_bad_field_refuses_the_record(tmp_path, cli, edit, problem):
    src = make_coco(tmp_path / "c")
    edit_coco(src, edit)
    lines = refuse(cli, src, "coco", tmp_path / "ds", "--images", tmp_path / "c" / "imgs")
    record = "images[1] (id 101)" if "width" in problem else "annotations[1] (id 2)"
    assert lines[0] == f"error: {src}: {record}: {problem}"
    assert lines[1].startswith(f"error: {src}: import refused: 1 error(s) in 1 of 4 records")


def test_coco_file_nested_too_deeply(tmp_path, cli):
    src = make_coco(tmp_path / "c")
    src.write_text("[" * 100_000)
    lines = refuse(cli, src, "coco", tmp_path / "ds", "--images", tmp_path / "c" / "imgs")
    assert lines == [f"error: {src}: invalid JSON: nested too deeply"]


def test_coco_image_linked_out_of_the_image_root_is_refused(tmp_path, cli):
    src = make_coco(tmp_path / "c")
    imgs = tmp_path / "c" / "imgs"
    outside = tmp_path / "secret.jpg"
    (imgs / "2.jpg").rename(outside)
    (imgs / "2.jpg").symlink_to(outside)
    lines = refuse(cli, src, "coco", tmp_path / "ds", "--images", imgs)
    assert lines[0] == (
        f"error: {src}: images[2] (id 102): file_name '2.jpg' is a link to {outside}, "
        f"outside the image root {imgs}"
    )
    # a link that stays inside the root is followed
    (imgs / "2.jpg").unlink()
    shutil.copyfile(outside, imgs / "real.jpg")
    (imgs / "2.jpg").symlink_to(imgs / "real.jpg")
    assert import_coco(cli, src, tmp_path / "ok").code == 0
