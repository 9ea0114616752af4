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
