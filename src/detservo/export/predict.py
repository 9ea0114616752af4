"""``detservo predict``: an exported model over images, folders and videos.

Writes each frame with its boxes drawn (``<out>/<source stem>/<name>.jpg``; videos:
``<video stem>/frame_000123.jpg``) and ``detections.json``:
``[{"source", "frame", "width", "height", "detections": [{"box_xyxy", "class_id",
"class", "score"}]}]`` (boxes in that image's pixels).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from detservo.errors import DetservoError
from detservo.export.runtime import OnnxModel

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".webp")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm")


def iter_frames(source: Path) -> Iterator[tuple[str, int, np.ndarray]]:
    """(source label, frame index, RGB frame) for an image, a folder (recursive) or a video."""
    from detservo.datasets.imageio import read_rgb

    if source.is_dir():
        paths = sorted(p for p in source.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
        if not paths:
            raise DetservoError("no images in folder", where=source)
        for p in paths:
            yield str(p), 0, read_rgb(p)
    elif source.suffix.lower() in IMAGE_SUFFIXES:
        if not source.is_file():
            raise DetservoError("image not found", where=source)
        yield str(source), 0, read_rgb(source)
    elif source.suffix.lower() in VIDEO_SUFFIXES:
        if not source.is_file():
            raise DetservoError("video not found", where=source)
        cap = cv2.VideoCapture(str(source))
        if not cap.isOpened():
            raise DetservoError("OpenCV cannot open the video", where=source)
        k = 0
        try:
            while True:
                ok, bgr = cap.read()
                if not ok:
                    break
                yield str(source), k, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
                k += 1
        finally:
            cap.release()
        if k == 0:
            raise DetservoError("video has no readable frames", where=source)
    else:
        raise DetservoError(
            f"not an image ({', '.join(IMAGE_SUFFIXES)}), video ({', '.join(VIDEO_SUFFIXES)}) "
            "or folder",
            where=source,
        )


def predict_sources(
    model_path: str | Path,
    sources: list[Path],
    out: str | Path,
    score_threshold: float | None = None,
    threads: int | None = None,
) -> dict:
    from detservo.atomic import atomic_file
    from detservo.datasets.draw import draw_boxes
    from detservo.datasets.imageio import write_image
    from detservo.progress import track

    model = OnnxModel(model_path, threads=threads, score_threshold=score_threshold)
    names = model.class_names
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    records = []
    n_det = 0
    for src in sources:
        src = Path(src)
        sub = out / src.stem
        for label, k, rgb in track(iter_frames(src), f"predict {src.name}"):
            d = model(rgb, "RGB")
            n_det += len(d)
            stem = (
                Path(label).stem
                if k == 0 and src.suffix.lower() not in VIDEO_SUFFIXES
                else f"frame_{k:06d}"
            )
            drawn = draw_boxes(rgb, d.boxes, d.class_ids.tolist(), names, d.scores.tolist())
            sub.mkdir(parents=True, exist_ok=True)
            write_image(sub / f"{stem}.jpg", drawn)
            records.append(
                {
                    "source": label,
                    "frame": k,
                    "width": int(rgb.shape[1]),
                    "height": int(rgb.shape[0]),
                    "image": str((sub / f"{stem}.jpg").relative_to(out)),
                    "detections": [
                        {
                            "box_xyxy": [float(v) for v in b],
                            "class_id": int(c),
                            "class": names[int(c)],
                            "score": float(s),
                        }
                        for b, c, s in zip(d.boxes, d.class_ids, d.scores, strict=True)
                    ],
                }
            )
    with atomic_file(out / "detections.json") as tmp:
        tmp.write_text(json.dumps(records, indent=1), encoding="utf-8")
    return {"frames": len(records), "detections": n_det}
