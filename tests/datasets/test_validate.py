"""Validation of canonical datasets: each corruption is found and named."""

import json
import shutil

import pytest

from detservo.datasets.validate import validate


def corrupt(root, split, fn):
    path = root / "annotations" / f"{split}.json"
    data = json.loads(path.read_text())
    fn(data)
    path.write_text(json.dumps(data))


def test_clean_dataset_is_valid(canonical, cli):
    report = validate(canonical)
    assert report.ok and not report.warnings
    assert report.stats["images"] == 12
    r = cli("data", "validate", canonical)
    assert r.code == 0 and "is valid" in r.out


@pytest.mark.parametrize(
    ("edit", "kind", "fragment"),
    [
        (
            lambda d: d["annotations"][0].update(bbox=[600, 10, 100, 20]),
            "bad-box",
            "past the 640 x 480 image",
        ),
        (
            lambda d: d["annotations"][0].update(bbox=[10, 10, 0, 20]),
            "bad-box",
            "zero or negative size",
        ),
        (lambda d: d["annotations"][0].update(category_id=7), "unknown-class", "category_id 7"),
        (
            lambda d: d["annotations"][1].update(id=d["annotations"][0]["id"]),
            "duplicate-id",
            "already used",
        ),
        (
            lambda d: d["images"][0].update(file_name="../../etc/hosts"),
            "unsafe-path",
            "leaves the dataset folder",
        ),
        (lambda d: d["images"][0].update(width=100), "size-mismatch", "record says 100 x 480"),
        (lambda d: d["categories"].pop(), "categories", "differ from dataset.yaml"),
        (lambda d: d["annotations"][0].pop("iscrowd"), "missing-field", "no 'iscrowd'"),
        (
            lambda d: d["annotations"][0].update(image_id=99999),
            "dangling-annotation",
            "image_id 99999",
        ),
    ],
)
def test_corruptions_are_errors(canonical, edit, kind, fragment):
    corrupt(canonical, "train", edit)
    report = validate(canonical)
    assert not report.ok
    hits = [f for f in report.errors if f.kind == kind]
    assert hits and fragment in hits[0].message, report.errors
    assert hits[0].where.startswith("annotations/train.json")


def test_duplicate_content_and_bad_image(canonical, cli, tmp_path):
    imgs = sorted((canonical / "images").rglob("*.jpg"))
    shutil.copyfile(imgs[0], imgs[1])
    imgs[2].write_bytes(imgs[2].read_bytes()[:500])
    report_path = tmp_path / "r.json"
    r = cli("data", "validate", canonical, "--json", report_path)
    assert r.code == 1
    report = json.loads(report_path.read_text())
    assert report["errors"] == {"duplicate-image": 1, "bad-image": 1}
    assert any("truncated JPEG" in line for line in r.error_lines)


def test_small_overshoot_is_a_warning(canonical):
    corrupt(
        canonical,
        "train",
        lambda d: d["annotations"][0].update(bbox=[-0.5, 10, 20, 20], area=400.0),
    )
    report = validate(canonical)
    assert report.ok
    assert report.counts("warning") == {"box-needs-clipping": 1}


def test_classes_without_physical_size_get_a_note(canonical, tmp_path):
    import yaml

    root = tmp_path / "ds"
    shutil.copytree(canonical, root)
    spec = yaml.safe_load((root / "dataset.yaml").read_text())
    for c in spec["classes"]:
        c.update(width=0.04, height=0.025)
    (root / "dataset.yaml").write_text(yaml.safe_dump(spec))
    assert "no-size" not in validate(root).counts("note")
    del spec["classes"][0]["width"]
    (root / "dataset.yaml").write_text(yaml.safe_dump(spec))
    report = validate(root)
    assert report.ok and report.counts("note")["no-size"] == 1
    note = next(f for f in report.findings if f.kind == "no-size")
    assert spec["classes"][0]["name"] in note.message
