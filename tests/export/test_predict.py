"""`detservo predict`: images, folders and a video in; drawn images and detections.json out."""

import json

import cv2
import numpy as np

from detservo.export.runtime import OnnxModel


def test_predict_images_folder_and_video(exported, toy_ds, tmp_path, cli):
    path, _ = exported
    images = sorted((toy_ds / "images").rglob("*.*"))[:2]
    video = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 5, (160, 120))
    assert w.isOpened()
    frames = [np.full((120, 160, 3), 40 * k, np.uint8) for k in range(3)]
    for f in frames:
        w.write(f)
    w.release()
    out = tmp_path / "pred"
    r = cli(
        "predict",
        "--model",
        path,
        images[0],
        toy_ds / "images",
        video,
        "--out",
        out,
        "--score",
        "0.01",
    )
    assert r.code == 0, r.err
    records = json.loads((out / "detections.json").read_text())
    n_folder = len(list((toy_ds / "images").rglob("*.*")))
    assert len(records) == 1 + n_folder + 3
    assert [r["frame"] for r in records[-3:]] == [0, 1, 2]
    first = records[0]
    ref = OnnxModel(path, score_threshold=0.01)(
        cv2.cvtColor(cv2.imread(str(images[0])), cv2.COLOR_BGR2RGB)
    )
    assert len(first["detections"]) == len(ref) > 0
    np.testing.assert_allclose([d["box_xyxy"] for d in first["detections"]], ref.boxes, atol=1e-4)
    assert all(d["class"] in ("disc", "block", "wedge") for d in first["detections"])
    for rec in records:
        img = cv2.imread(str(out / rec["image"]))
        assert img is not None and img.shape[:2] == (rec["height"], rec["width"])
    r = cli("predict", "--model", path, tmp_path / "notes.txt", "--out", out)
    assert r.code == 1 and "not an image" in r.err


def _sized(src, dst, size):
    """Write the image at ``src`` to ``dst`` (format from its suffix), resized to (w, h)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(dst), cv2.resize(cv2.imread(str(src)), size))
    return dst


def test_predict_gives_every_source_its_own_drawn_file(exported, toy_ds, tmp_path, cli):
    path, _ = exported
    img = sorted((toy_ds / "images").rglob("*.*"))[0]
    shots = tmp_path / "shots"
    sources = [
        _sized(img, shots / "a" / "img.jpg", (160, 120)),
        _sized(img, shots / "b" / "img.jpg", (200, 150)),
        _sized(img, shots / "shot.png", (240, 180)),
        _sized(img, shots / "shot.jpg", (120, 90)),
    ]
    out = tmp_path / "pred"
    r = cli("predict", "--model", path, *sources, sources[0], "--out", out, "--score", "0.01")
    assert r.code == 0, r.err
    records = json.loads((out / "detections.json").read_text())
    assert [rec["source"] for rec in records] == [str(s) for s in [*sources, sources[0]]]
    assert [rec["image"] for rec in records] == [
        "a/img.jpg",
        "b/img.jpg",
        "shot.png.jpg",
        "shot.jpg",
        "a/img~2.jpg",  # the same file given twice
    ]
    for rec in records:
        drawn = cv2.imread(str(out / rec["image"]))
        assert drawn.shape[:2] == (rec["height"], rec["width"])
        assert drawn.shape[:2] == cv2.imread(rec["source"]).shape[:2]
    # a folder source is its own root
    out = tmp_path / "drawn"
    r = cli("predict", "--model", path, shots, "--out", out)
    assert r.code == 0, r.err
    records = json.loads((out / "detections.json").read_text())
    assert sorted(rec["image"] for rec in records) == [
        "a/img.jpg",
        "b/img.jpg",
        "shot.jpg",
        "shot.png.jpg",
    ]


def test_predict_skips_and_reports_an_image_it_cannot_decode(exported, toy_ds, tmp_path, cli):
    path, _ = exported
    good = tmp_path / "good.jpg"
    good.write_bytes(sorted((toy_ds / "images").rglob("*.*"))[0].read_bytes())
    bad = tmp_path / "bad.jpg"
    bad.write_bytes(b"\xff\xd8 not a JPEG at all")
    out = tmp_path / "pred"
    r = cli("predict", "--model", path, bad, good, "--out", out)
    assert r.code == 0, r.err
    assert [line for line in r.err.splitlines() if line.startswith("skipped:")] == [
        f"skipped: {bad}: corrupt JPEG header (bad marker)"
    ]
    assert "1 sources skipped" in r.out
    records = json.loads((out / "detections.json").read_text())
    assert records[0] == {
        "source": str(bad),
        "frame": 0,
        "error": "corrupt JPEG header (bad marker)",
    }
    assert records[1]["source"] == str(good) and (out / records[1]["image"]).is_file()
    assert sorted(p.name for p in out.iterdir()) == ["detections.json", "good.jpg"]
    # nothing readable at all: an error, with the report still written
    r = cli("predict", "--model", path, bad, "--out", tmp_path / "none")
    assert r.code == 1
    assert r.error_lines == [
        f"error: {tmp_path / 'none'}: no frame could be read (1 sources skipped; see "
        "detections.json)"
    ]
    assert json.loads((tmp_path / "none" / "detections.json").read_text())[0]["error"]


def test_predict_refuses_a_missing_source_before_any_work(exported, toy_ds, tmp_path, cli):
    path, _ = exported
    good = sorted((toy_ds / "images").rglob("*.*"))[0]
    out = tmp_path / "pred"
    r = cli("predict", "--model", path, good, tmp_path / "missing.jpg", "--out", out)
    assert r.code == 1
    assert r.error_lines == [f"error: {tmp_path / 'missing.jpg'}: image not found"]
    assert not out.exists()
