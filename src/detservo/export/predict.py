"""``detservo predict``: an exported model over images, folders and videos.

The drawn frames mirror the sources' tree under ``out``: each source's path relative to
the sources' common folder (a folder source counts as its own root), so ``a/img.jpg``
and ``b/img.jpg`` give ``out/a/img.jpg`` and ``out/b/img.jpg``. Drawn frames are JPEG:
a ``.jpg``/``.jpeg`` source keeps its name, any other gets ``.jpg`` appended to its
whole name (``shot.png`` gives ``shot.png.jpg``, beside ``shot.jpg``). A video's frames
go into a folder named as the video (``clip.mp4/frame_000123.jpg``). A name that is
still taken (the same file given twice) gets ``~2``, ``~3``... before its suffix. The
names depend only on the sources given, not on what is already in ``out``.

``detections.json`` is a list with one record per frame: ``{"source", "frame", "width",
"height", "image", "detections": [{"box_xyxy", "class_id", "class", "score"}]}``
(``image`` relative to ``out``, boxes in that frame's pixels). A source whose contents
cannot be decoded (a corrupt image, a video without a readable frame) is skipped: its
record is ``{"source", "frame": 0, "error"}``, without image or detections.

A source that does not exist, has an unknown suffix, is a folder without images or a
video OpenCV cannot open is refused before the model is loaded, and nothing is written.
Files under ``out`` are never taken as sources (``predict shots/ --out shots/drawn``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import cv2

from detservo.datasets.imageio import IMAGE_SUFFIXES, image_files
from detservo.errors import DetservoError

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm")


@dataclass(frozen=True)
class Item:
    """One image or video to run on, and where its drawn frames go (relative to out)."""

    path: Path  # as given (folder sources: the folder joined with the file's subpath)
    video: bool
    drawn: PurePosixPath  # image: the drawn file; video: the folder of its frames


def _is_under(path: Path, folder: Path) -> bool:
    try:
        Path(os.path.abspath(path)).relative_to(os.path.abspath(folder))
    except ValueError:
        return False
    return True


def _expand(source: Path, out: Path) -> list[tuple[Path, bool]]:
    """(path, is video) for one source argument; refuses what cannot be a source."""
    if source.is_dir():
        paths = [p for p in image_files(source) if not _is_under(p, out)]
        if not paths:
            raise DetservoError("no images in folder", where=source)
        return [(p, False) for p in paths]
    suffix = source.suffix.lower()
    if suffix in IMAGE_SUFFIXES:
        if not source.is_file():
            raise DetservoError("image not found", where=source)
        return [(source, False)]
    if suffix in VIDEO_SUFFIXES:
        if not source.is_file():
            raise DetservoError("video not found", where=source)
        cap = cv2.VideoCapture(str(source))
        opened = cap.isOpened()
        cap.release()
        if not opened:
            raise DetservoError("OpenCV cannot open the video", where=source)
        return [(source, True)]
    raise DetservoError(
        f"not an image ({', '.join(IMAGE_SUFFIXES)}), video ({', '.join(VIDEO_SUFFIXES)}) "
        "or folder",
        where=source,
    )


def _claim(name: PurePosixPath, taken: set[str]) -> PurePosixPath:
    """``name``, or ``stem~k`` + suffix for the smallest k >= 2 whose name is free (the
    comparison ignores case, for case-insensitive file systems)."""
    candidate, k = name, 2
    while candidate.as_posix().casefold() in taken:
        candidate = name.with_name(f"{name.stem}~{k}{name.suffix}")
        k += 1
    taken.add(candidate.as_posix().casefold())
    return candidate


def plan_sources(sources: list[Path], out: str | Path) -> list[list[Item]]:
    """The items of each source argument with their unique drawn names (see module doc)."""
    out = Path(out)
    expanded = [_expand(Path(s), out) for s in sources]
    roots = [
        os.path.abspath(s) if Path(s).is_dir() else os.path.dirname(os.path.abspath(s))
        for s in sources
    ]
    root = os.path.commonpath(roots)
    taken: set[str] = set()
    plan = []
    for entries in expanded:
        items = []
        for path, video in entries:
            rel = PurePosixPath(Path(os.path.relpath(os.path.abspath(path), root)).as_posix())
            if not video and rel.suffix.lower() not in (".jpg", ".jpeg"):
                rel = rel.with_name(rel.name + ".jpg")
            items.append(Item(path, video, _claim(rel, taken)))
        plan.append(items)
    return plan


def _frames(item: Item):
    """(frame index, RGB frame, drawn name) of an image or video; DetservoError if the
    source has no readable frame."""
    if not item.video:
        from detservo.datasets.imageio import read_rgb

        yield 0, read_rgb(item.path), item.drawn
        return
    cap = cv2.VideoCapture(str(item.path))
    k = 0
    try:
        while True:
            ok, bgr = cap.read()
            if not ok:
                break
            yield k, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), item.drawn / f"frame_{k:06d}.jpg"
            k += 1
    finally:
        cap.release()
    if k == 0:
        raise DetservoError("video has no readable frames", where=item.path)


def predict_sources(
    model_path: str | Path,
    sources: list[Path],
    out: str | Path,
    score_threshold: float | None = None,
    threads: int | None = None,
) -> dict:
    """Run the model on every frame of ``sources``; write the drawn frames and
    ``detections.json`` into ``out``. Returns ``{"frames", "detections", "skipped":
    [(source, message)]}`` (the sources skipped, see module doc)."""
    from detservo.atomic import atomic_file
    from detservo.datasets.draw import draw_boxes
    from detservo.datasets.imageio import write_image
    from detservo.export.runtime import OnnxModel
    from detservo.progress import track

    out = Path(out)
    plan = plan_sources(sources, out)
    model = OnnxModel(model_path, threads=threads, score_threshold=score_threshold)
    names = model.class_names
    records: list[dict] = []
    skipped: list[tuple[str, str]] = []
    n_det = n_frames = 0
    for src, items in zip(sources, plan, strict=True):
        for item in track(items, f"predict {Path(src).name}"):
            label = str(item.path)
            try:
                for k, rgb, drawn_name in _frames(item):
                    d = model(rgb, "RGB")
                    n_det += len(d)
                    n_frames += 1
                    drawn = draw_boxes(rgb, d.boxes, d.class_ids.tolist(), names, d.scores.tolist())
                    write_image(out / drawn_name, drawn)
                    records.append(
                        {
                            "source": label,
                            "frame": k,
                            "width": int(rgb.shape[1]),
                            "height": int(rgb.shape[0]),
                            "image": drawn_name.as_posix(),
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
            except DetservoError as exc:
                problem = exc.problem if exc.where == label else str(exc)
                skipped.append((label, problem))
                records.append({"source": label, "frame": 0, "error": problem})
    out.mkdir(parents=True, exist_ok=True)
    with atomic_file(out / "detections.json") as tmp:
        tmp.write_text(json.dumps(records, indent=1), encoding="utf-8")
    return {"frames": n_frames, "detections": n_det, "skipped": skipped}
