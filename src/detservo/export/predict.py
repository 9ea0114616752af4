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
video OpenCV cannot open is refused before the model is loaded, and nothing is written;
so is an ``out`` that is, contains or lies inside a source or the model, or that holds
an image a folder source reaches through a link
(``predict shots/ --out shots/drawn``: write it beside, ``--out shots-drawn``).

``out`` is written as one folder (:func:`detservo.atomic.atomic_dir`): the drawn frames
and ``detections.json`` appear together when the run ends, or not at all. An ``out``
that exists is refused unless ``overwrite``, which replaces it whole, so the frames of
an earlier run never lie beside the detections of another; of two runs into one new
``out`` at once, the second to finish is refused.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import cv2

from detservo.datasets.imageio import IMAGE_SUFFIXES, image_files
from detservo.errors import DetservoError
from detservo.outputs import check_not_in_place

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm")


@dataclass(frozen=True)
class Item:
    """One image or video to run on, and where its drawn frames go (relative to out)."""

    path: Path  # as given (folder sources: the folder joined with the file's subpath)
    video: bool
    drawn: PurePosixPath  # image: the drawn file; video: the folder of its frames


def _expand(source: Path) -> list[tuple[Path, bool]]:
    """(path, is video) for one source argument; refuses what cannot be a source."""
    if source.is_dir():
        paths = image_files(source)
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


def plan_sources(sources: list[Path]) -> list[list[Item]]:
    """The items of each source argument with their unique drawn names (see module doc)."""
    expanded = [_expand(Path(s)) for s in sources]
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
    overwrite: bool = False,
) -> dict:
    """Run the model on every frame of ``sources``; write the drawn frames and
    ``detections.json`` as the folder ``out`` (replacing it whole with ``overwrite``).
    Returns ``{"frames", "detections", "skipped": [(source, message)]}`` (the sources
    skipped, see module doc)."""
    from detservo.atomic import atomic_dir

    out = Path(out)
    check_not_in_place(out, [model_path, *sources])
    plan = plan_sources(sources)
    check_not_in_place(out, [item.path for items in plan for item in items])
    with atomic_dir(out, overwrite) as tmp:
        return _predict_into(tmp, model_path, sources, plan, score_threshold, threads)


def _predict_into(
    tmp: Path,
    model_path: str | Path,
    sources: list[Path],
    plan: list[list[Item]],
    score_threshold: float | None,
    threads: int | None,
) -> dict:
    """The work of :func:`predict_sources`, written into the folder ``tmp``."""
    from detservo.datasets.draw import draw_boxes
    from detservo.datasets.imageio import write_image
    from detservo.export.runtime import OnnxModel
    from detservo.progress import track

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
                    write_image(tmp / drawn_name, drawn)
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
    (tmp / "detections.json").write_text(json.dumps(records, indent=1), encoding="utf-8")
    return {"frames": n_frames, "detections": n_det, "skipped": skipped}
