"""darknet import/export: the AlexeyAB layout, the round trip, and every malformed case."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from detservo.datasets import load
from detservo.datasets.boxes import xywh_to_xyxy

from .test_imageio import fake_png_header


def read_labels(obj_data: Path) -> dict[bytes, list[list[float]]]:
    """image bytes -> sorted label rows, straight from a darknet folder (independent parser)."""
    base = obj_data.parent
    out = {}
    for key in ("train", "valid"):
        text = (
            (obj_data.parent / f"{key}.txt").read_text()
            if (obj_data.parent / f"{key}.txt").exists()
            else ""
        )
        for line in text.split():
            img = base / line if (base / line).exists() else base.parent / line
            rows = [
                list(map(float, r.split()))
                for r in img.with_suffix(".txt").read_text().splitlines()
                if r.strip()
            ]
            out[img.read_bytes()] = sorted(rows)
    return out


def test_import_keeps_splits_and_pixels(toy_darknet, tmp_path, cli):
    out = tmp_path / "ds"
    r = cli("data", "import", toy_darknet, "--format", "darknet", "--out", out)
    assert r.code == 0, r.err
    ds = load(out)
    assert ds.class_names == ["disc", "block", "wedge"]
    assert set(ds.splits) == {"train", "val"}
    assert len(ds["train"]) + len(ds["val"]) == 12
    # independent check of one box: the label line, converted by hand
    rec = ds["val"].images[0]
    src_txt = (
        toy_darknet.parent.parent / "data" / "obj" / Path(rec["file_name"]).with_suffix(".txt").name
    )
    c, cx, cy, w, h = map(float, src_txt.read_text().splitlines()[0].split())
    ann = ds["val"].annotations_of(rec["id"])[0]
    W, H = rec["width"], rec["height"]
    assert ann["category_id"] == int(c)
    assert ann["bbox"] == pytest.approx(
        [(cx - w / 2) * W, (cy - h / 2) * H, w * W, h * H], abs=1e-9
    )
    assert ann["area"] == pytest.approx(w * W * h * H)
    boxes, _labels = ds["val"].targets(0)
    assert np.allclose(boxes[0], xywh_to_xyxy(ann["bbox"])[0])
    sample = ds["val"].sample(0)
    assert sample.image.shape == (H, W, 3)


def test_round_trip_darknet_canonical_darknet(toy_darknet, tmp_path, cli):
    assert cli("data", "import", toy_darknet, "-f", "darknet", "-o", tmp_path / "ds").code == 0
    assert (
        cli("data", "export", tmp_path / "ds", "-f", "darknet", "-o", tmp_path / "back").code == 0
    )
    before, after = read_labels(toy_darknet), read_labels(tmp_path / "back" / "obj.data")
    assert before.keys() == after.keys()  # every image byte for byte
    for key, rows in before.items():
        assert len(rows) == len(after[key])
        assert np.abs(np.array(rows) - np.array(after[key])).max(initial=0) <= 1e-6
    # and the exported folder is itself importable
    assert (
        cli(
            "data",
            "import",
            tmp_path / "back" / "obj.data",
            "-f",
            "darknet",
            "-o",
            tmp_path / "again",
        ).code
        == 0
    )


def test_export_yolo_and_coco_reimport_identically(canonical, tmp_path, cli):
    ref = load(canonical)
    for fmt, src in (("yolo", "yolo"), ("coco", "coco/annotations")):
        assert cli("data", "export", canonical, "-f", fmt, "-o", tmp_path / fmt).code == 0
        args = ["data", "import", tmp_path / src, "-f", fmt, "-o", tmp_path / f"re-{fmt}"]
        if fmt == "coco":
            args += ["--images", tmp_path / "coco" / "images"]
        r = cli(*args)
        assert r.code == 0, r.err
        again = load(tmp_path / f"re-{fmt}")
        assert again.class_names == ref.class_names
        for split in ref.splits:
            a = {
                Path(r["file_name"]).name: sorted(map(tuple, np.round(ref[split].targets(i)[0], 6)))
                for i, r in enumerate(ref[split].images)
            }
            b = {
                Path(r["file_name"]).name: sorted(
                    map(tuple, np.round(again[split].targets(i)[0], 6))
                )
                for i, r in enumerate(again[split].images)
            }
            assert a == b, (fmt, split)


def first_label(obj: Path) -> Path:
    return sorted((obj.parent / "obj").glob("*.txt"))[0]


def first_image(obj: Path) -> Path:
    return sorted((obj.parent / "obj").glob("*.jpg"))[0]


def refuse(cli, obj, tmp_path, *fragments):
    """Import must fail, write nothing, and say each fragment on one error line."""
    out = tmp_path / "out"
    r = cli("data", "import", obj, "--format", "darknet", "--out", out)
    assert r.code == 1, r.err
    assert not out.exists()
    assert not list(tmp_path.glob(".out.tmp-*"))
    lines = r.error_lines
    assert lines, r.err
    assert any(all(f in line for f in fragments) for line in lines), (fragments, lines)
    assert "Traceback" not in r.err
    return r


def test_missing_image(toy_darknet, tmp_path, cli):
    img = first_image(toy_darknet)
    img.unlink()
    refuse(cli, toy_darknet, tmp_path, "image file not found", img.name, ".txt:")


def test_truncated_jpeg(toy_darknet, tmp_path, cli):
    img = first_image(toy_darknet)
    img.write_bytes(img.read_bytes()[:3000])
    refuse(cli, toy_darknet, tmp_path, "truncated JPEG", img.name)


def test_corrupt_jpeg(toy_darknet, tmp_path, cli):
    img = first_image(toy_darknet)
    img.write_bytes(b"\xff\xd8\xff\xe0" + b"\x13" * 500 + b"\xff\xd9")
    refuse(cli, toy_darknet, tmp_path, "corrupt JPEG", img.name)


def test_empty_label_file_means_no_objects(toy_darknet, tmp_path, cli):
    lbl = first_label(toy_darknet)
    lbl.write_text("")
    r = cli("data", "import", toy_darknet, "-f", "darknet", "-o", tmp_path / "ds")
    assert r.code == 0, r.err
    ds = load(tmp_path / "ds")
    rec = next(
        r
        for s in ds.splits.values()
        for r in s.images
        if r["file_name"].endswith(lbl.stem + ".jpg")
    )
    split = next(s for s in ds.splits.values() if rec in s.images)
    assert split.annotations_of(rec["id"]) == []
    assert "warning" not in r.err


@pytest.mark.parametrize("fields", [4, 6])
def test_label_line_field_count(toy_darknet, tmp_path, cli, fields):
    lbl = first_label(toy_darknet)
    lbl.write_text(lbl.read_text() + " ".join(["0"] + ["0.5"] * (fields - 1)) + "\n")
    n = len(lbl.read_text().splitlines())
    refuse(cli, toy_darknet, tmp_path, f"{lbl.name}:{n}", f"has {fields} fields, expected 5")


def test_class_id_past_names(toy_darknet, tmp_path, cli):
    lbl = first_label(toy_darknet)
    lbl.write_text("3 0.5 0.5 0.1 0.1\n")
    refuse(cli, toy_darknet, tmp_path, f"{lbl.name}:1", "class id 3 is past the names list")


@pytest.mark.parametrize("line", ["0 -0.1 0.5 0.1 0.1", "0 0.5 1.2 0.1 0.1"])
def test_coordinates_outside_unit_range(toy_darknet, tmp_path, cli, line):
    lbl = first_label(toy_darknet)
    lbl.write_text(line + "\n")
    refuse(cli, toy_darknet, tmp_path, f"{lbl.name}:1", "outside [0, 1]")


def test_zero_width_box(toy_darknet, tmp_path, cli):
    lbl = first_label(toy_darknet)
    lbl.write_text("1 0.5 0.5 0 0.2\n")
    refuse(cli, toy_darknet, tmp_path, f"{lbl.name}:1", "zero-width box")


def test_image_listed_twice(toy_darknet, tmp_path, cli):
    train = toy_darknet.parent / "train.txt"
    first = train.read_text().splitlines()[0]
    with open(toy_darknet.parent / "valid.txt", "a") as f:
        f.write(first + "\n")
    refuse(cli, toy_darknet, tmp_path, "listed twice", "valid.txt:")


def test_same_image_content_twice(toy_darknet, tmp_path, cli):
    imgs = sorted((toy_darknet.parent / "obj").glob("*.jpg"))
    imgs[1].write_bytes(imgs[0].read_bytes())
    refuse(cli, toy_darknet, tmp_path, "same image content as")


def test_missing_names_file(toy_darknet, tmp_path, cli):
    (toy_darknet.parent / "obj.names").unlink()
    r = refuse(cli, toy_darknet, tmp_path, "obj.data", "names file 'data/obj.names' not found")
    assert len(r.error_lines) == 1


def test_label_file_not_utf8(toy_darknet, tmp_path, cli):
    lbl = first_label(toy_darknet)
    lbl.write_bytes(b"0 0.5 0.5 0.1 0.1 \xff\xfe\n")
    refuse(cli, toy_darknet, tmp_path, lbl.name, "not UTF-8")


def test_png_modes_decoded_to_rgb_and_reported(toy_darknet, tmp_path, cli):
    imgs = sorted((toy_darknet.parent / "obj").glob("*.jpg"))[:3]
    rng = np.random.default_rng(0)
    train = toy_darknet.parent / "train.txt"
    valid = toy_darknet.parent / "valid.txt"
    modes = [
        rng.integers(0, 65535, (48, 64, 3), dtype=np.uint16),
        rng.integers(0, 255, (48, 64), dtype=np.uint8),
        rng.integers(0, 255, (48, 64, 4), dtype=np.uint8),
    ]
    for img, arr in zip(imgs, modes, strict=True):
        png = img.with_suffix(".png")
        cv2.imwrite(str(png), arr)
        img.unlink()
        for lst in (train, valid):
            lst.write_text(lst.read_text().replace(img.name, png.name))
    report = tmp_path / "report.json"
    r = cli("data", "import", toy_darknet, "-f", "darknet", "-o", tmp_path / "ds", "--json", report)
    assert r.code == 0, r.err
    notes = json.loads(report.read_text())["notes"]
    assert notes == {"converted-16-bit": 1, "converted-grayscale": 1, "converted-alpha": 1}
    for text in ("16-bit", "grayscale", "alpha"):
        assert text in r.err
    ds = load(tmp_path / "ds")
    for split in ds.splits.values():
        for i, rec in enumerate(split.images):
            if rec["file_name"].endswith(".png"):
                assert split.read_image(i).shape == (48, 64, 3)


def test_huge_image_header_refused(toy_darknet, tmp_path, cli):
    img = first_image(toy_darknet)
    big = img.with_suffix(".png")
    big.write_bytes(fake_png_header(30000, 30000))
    img.unlink()
    for lst in ("train.txt", "valid.txt"):
        p = toy_darknet.parent / lst
        p.write_text(p.read_text().replace(img.name, big.name))
    refuse(cli, toy_darknet, tmp_path, big.name, "30000 x 30000", "refused before decoding")


def test_skip_bad_imports_the_rest_and_reports(toy_darknet, tmp_path, cli):
    lbl = first_label(toy_darknet)
    lbl.write_text("0 0.5 0.5 0.1\n")
    r = cli("data", "import", toy_darknet, "-f", "darknet", "-o", tmp_path / "ds", "--skip-bad")
    assert r.code == 0, r.err
    assert load(tmp_path / "ds").num_images() == 11
    skipped = [line for line in r.err.splitlines() if line.startswith("skipped:")]
    assert len(skipped) == 1 and "has 4 fields" in skipped[0]
    assert "11 images" in r.out and "1 records skipped" in r.out


def test_slightly_overshooting_box_is_clipped_with_warning(toy_darknet, tmp_path, cli):
    lbl = first_label(toy_darknet)
    lbl.write_text("1 0.05 0.5 0.1005 0.2\n")  # left edge at -0.0003 * 640 = -0.16 px
    r = cli("data", "import", toy_darknet, "-f", "darknet", "-o", tmp_path / "ds")
    assert r.code == 0, r.err
    assert "box-clipped" in r.err
    ds = load(tmp_path / "ds")
    xs = [a["bbox"][0] for s in ds.splits.values() for a in s.annotations]
    assert min(xs) == 0.0


def test_output_not_clobbered(canonical, toy_darknet, cli):
    r = cli("data", "import", toy_darknet, "-f", "darknet", "-o", canonical)
    assert r.code == 1 and "output exists" in r.err


def test_jpeg_cut_short_with_end_marker_is_refused(toy_darknet, tmp_path, cli):
    img = first_image(toy_darknet)
    data = img.read_bytes()
    img.write_bytes(data[: len(data) // 2] + b"\xff\xd9")
    refuse(cli, toy_darknet, tmp_path, img.name, "corrupt JPEG", "premature end of data segment")


def test_jpeg_with_bytes_after_the_end_marker_is_imported(toy_darknet, tmp_path, cli):
    img = first_image(toy_darknet)
    img.write_bytes(img.read_bytes() + b"\x00metadata a camera appended\n" * 4)
    r = cli("data", "import", toy_darknet, "-f", "darknet", "-o", tmp_path / "ds")
    assert r.code == 0, r.err
    assert load(tmp_path / "ds").num_images() == 12


def test_class_name_listed_twice(toy_darknet, tmp_path, cli):
    names = toy_darknet.parent / "obj.names"
    names.write_text("disc\nblock\ndisc\n")
    r = refuse(cli, toy_darknet, tmp_path)
    assert r.error_lines == [f"error: {names}:3: class name 'disc' is listed twice (lines 1 and 3)"]


def tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def test_darknet_export_import_is_a_fixed_point(canonical, tmp_path, cli):
    names = [r["file_name"] for s in load(canonical).splits.values() for r in s.images]
    for k in (1, 2):
        assert (
            cli("data", "export", canonical, "-f", "darknet", "-o", tmp_path / f"dk{k}").code == 0
        )
        canonical = tmp_path / f"ds{k}"
        r = cli(
            "data", "import", tmp_path / f"dk{k}" / "obj.data", "-f", "darknet", "-o", canonical
        )
        assert r.code == 0, r.err
        assert [r["file_name"] for s in load(canonical).splits.values() for r in s.images] == names
    first, second = tree(tmp_path / "dk1"), tree(tmp_path / "dk2")
    assert first == second and all(p.count("obj/") == 1 for p in first if p.endswith(".jpg"))


def _labelled_folder(root: Path) -> Path:
    """A darknet data set as it is often shared: obj.names and images in nested folders
    (portrait frames), a label file beside each but one."""
    rng = np.random.default_rng(4)
    (root / "day1" / "r4").mkdir(parents=True)
    (root / "day2").mkdir()
    (root / "obj.names").write_text("ball\nobstacle\ngoal post\n")
    for rel, label in [
        ("day1/r4/a.jpg", "0 0.5 0.5 0.25 0.125\n2 0.25 0.75 0.1 0.2\n"),
        ("day1/r4/b.jpg", None),
        ("day2/c.png", "1 0.5 0.25 0.5 0.25\n"),
    ]:
        cv2.imwrite(str(root / rel), rng.integers(0, 255, (80, 60, 3), dtype=np.uint8))
        if label is not None:
            (root / rel).with_suffix(".txt").write_text(label)
    return root


def test_a_folder_of_labelled_images_with_a_names_file_imports(tmp_path, cli):
    src = _labelled_folder(tmp_path / "msl")
    r = cli("data", "import", src, "-f", "darknet", "-o", tmp_path / "ds")
    assert r.code == 0, r.err
    assert "no label file" in r.out + r.err  # the unlabelled frame is a background image
    ds = load(tmp_path / "ds")
    assert list(ds.splits) == ["all"] and ds.class_names == ["ball", "obstacle", "goal post"]
    split = ds["all"]
    names = {rec["file_name"]: split.annotations_of(rec["id"]) for rec in split.images}
    assert set(names) == {"day1/r4/a.jpg", "day1/r4/b.jpg", "day2/c.png"}
    assert names["day1/r4/b.jpg"] == []
    a = sorted(names["day1/r4/a.jpg"], key=lambda x: x["category_id"])
    # 60 x 80 portrait frame: cx 0.5 w 0.25 -> x 22.5..37.5; cy 0.5 h 0.125 -> y 35..45
    assert [x["category_id"] for x in a] == [0, 2]
    np.testing.assert_allclose(a[0]["bbox"], [22.5, 35.0, 15.0, 10.0], atol=1e-6)


def test_a_folder_without_obj_data_needs_one_names_file(tmp_path, cli):
    src = _labelled_folder(tmp_path / "msl")
    (src / "obj.names").rename(src / "a.names")
    (src / "b.names").write_text("x\n")
    r = cli("data", "import", src, "-f", "darknet", "-o", tmp_path / "ds")
    assert r.code == 1 and not (tmp_path / "ds").exists()
    assert r.error_lines == [
        f"error: {src}: no obj.data here, and no single names file to read the classes from "
        "(obj.names or one *.names; found: a.names, b.names)"
    ]
    (src / "b.names").unlink()
    assert cli("data", "import", src, "-f", "darknet", "-o", tmp_path / "ds").code == 0


def test_a_folder_with_a_names_file_and_no_images_is_refused(tmp_path, cli):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "obj.names").write_text("ball\n")
    r = cli("data", "import", tmp_path / "empty", "-f", "darknet", "-o", tmp_path / "ds")
    assert r.code == 1 and "no images" in r.error_lines[0]
