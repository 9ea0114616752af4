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


@pytest.mark.parametrize(
    ("edit", "record", "problem"),
    [
        (lambda d: d["images"][0].pop("id"), "images[0]", "record has no 'id'"),
        (lambda d: d["images"][0].update(id=[1]), "images[0]", "'id' must be an integer, got [1]"),
        (
            lambda d: d["images"][0].update(id=True),
            "images[0]",
            "'id' must be an integer, got True",
        ),
        (
            lambda d: d["annotations"][0].pop("image_id"),
            "annotations[0]",
            "record has no 'image_id'",
        ),
        (
            lambda d: d["annotations"][1].update(id=[2]),
            "annotations[1]",
            "'id' must be an integer, got [2]",
        ),
        (
            lambda d: d["images"].__setitem__(1, 7),
            "images[1]",
            "record must be an object, got int 7",
        ),
        (
            lambda d: d["annotations"].__setitem__(0, "x"),
            "annotations[0]",
            "record must be an object, got str 'x'",
        ),
    ],
)
def test_unindexable_records_are_one_line(canonical, cli, edit, record, problem):
    corrupt(canonical, "train", edit)
    r = cli("data", "validate", canonical)
    assert r.code == 1 and "Traceback" not in r.err
    assert r.error_lines == [
        f"error: {canonical / 'annotations' / 'train.json'}: {record}: {problem}"
    ]


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("[]", "expected a JSON object (COCO instances), got a list"),
        ("[" * 100_000, "invalid JSON: nested too deeply"),
    ],
)
def test_annotation_file_that_is_no_coco_object(canonical, cli, text, problem):
    path = canonical / "annotations" / "train.json"
    path.write_text(text)
    r = cli("data", "validate", canonical)
    assert r.code == 1 and r.error_lines == [f"error: {path}: {problem}"]


@pytest.mark.parametrize(
    ("edit", "kind", "message"),
    [
        (
            lambda d: d["images"][0].update(width="640"),
            "bad-field",
            "width '640': not a positive integer",
        ),
        (
            lambda d: d["images"][0].update(height=0),
            "bad-field",
            "height 0: not a positive integer",
        ),
        (
            lambda d: d["annotations"][0].update(iscrowd="yes"),
            "bad-field",
            "iscrowd must be 0 or 1, got 'yes'",
        ),
        (
            lambda d: d["annotations"][0].update(bbox=[True, 10, 20, 20]),
            "bad-box",
            "bbox must be 4 numbers, got [True, 10, 20, 20]",
        ),
        (
            lambda d: d["annotations"][0].update(category_id=True),
            "unknown-class",
            "category_id True is not an integer (0..2)",
        ),
        (lambda d: d["annotations"][0].update(area=True), "missing-field", "no numeric 'area'"),
    ],
)
def test_bad_field_types_are_errors(canonical, edit, kind, message):
    corrupt(canonical, "train", edit)
    report = validate(canonical)
    assert [(f.kind, f.message) for f in report.errors] == [(kind, message)]
    assert report.errors[0].where.startswith("annotations/train.json: ")


def test_image_linked_out_of_the_dataset(canonical, tmp_path):
    rec = json.loads((canonical / "annotations" / "train.json").read_text())["images"][0]
    image = canonical / "images" / rec["file_name"]
    outside = tmp_path / "elsewhere.jpg"
    image.rename(outside)
    image.symlink_to(outside)
    report = validate(canonical)
    assert [(f.kind, f.message) for f in report.errors] == [
        (
            "unsafe-path",
            f"images/{rec['file_name']} is a link to {outside}, outside the dataset's images/ folder",
        )
    ]


def test_jpeg_cut_short_with_end_marker_is_an_error(canonical, cli):
    rec = json.loads((canonical / "annotations" / "train.json").read_text())["images"][0]
    image = canonical / "images" / rec["file_name"]
    data = image.read_bytes()
    image.write_bytes(data[: len(data) // 2] + b"\xff\xd9")
    r = cli("data", "validate", canonical)
    assert r.code == 1
    assert r.error_lines[0] == (
        f"error: annotations/train.json: images[0] (id {rec['id']}): images/{rec['file_name']}: "
        "corrupt JPEG (the decoder reports: Corrupt JPEG data: premature end of data segment)"
    )


def test_alias_bomb_in_dataset_yaml_is_refused_at_once(canonical, cli):
    import time

    spec = canonical / "dataset.yaml"
    levels = ["  l0: &l0 [x, x, x, x, x, x, x, x, x]"]
    levels += [f"  l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, 9)]
    text = spec.read_text().replace("provenance:\n", "provenance:\n" + "\n".join(levels) + "\n")
    spec.write_text(text)
    assert len(text) < 1500
    start = time.perf_counter()
    r = cli("data", "validate", canonical)
    assert time.perf_counter() - start < 5
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith("  l4:"))
    assert r.code == 1 and r.error_lines == [
        f"error: {spec}:{line}: invalid YAML: aliases repeat more than 10,000 values (an alias bomb?)"
    ]
