"""What a format reader produces before anything is written: a list of image items.

Readers (darknet, YOLO, COCO) only parse; :mod:`detservo.datasets.importer`
then checks every image and box and writes the canonical dataset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from detservo.datasets.report import Report
from detservo.errors import DetservoError


@dataclass
class SourceBox:
    """One object as the source states it: ``values`` are normalised (cx, cy, w, h)
    when ``normalised`` (darknet, YOLO), else pixel (x, y, w, h) (COCO)."""

    where: str
    label: int
    values: tuple[float, float, float, float]
    normalised: bool
    iscrowd: int = 0


@dataclass
class SourceItem:
    split: str
    image: Path  # the source image file
    name: str  # wanted relative path inside the dataset's images/
    where: str  # where this image is listed (list file:line, JSON record)
    boxes: list[SourceBox] = field(default_factory=list)
    problems: list[tuple[str, str, str]] = field(default_factory=list)  # (kind, where, message)
    declared_size: tuple[int, int] | None = None  # (width, height) a COCO record states

    def fail(self, kind: str, where: str, message: str) -> None:
        self.problems.append((kind, where, message))


@dataclass
class Source:
    """What a reader found. ``inputs``: every file it read besides the images (the data
    file, names file, image lists, label files) and every folder it listed, so that an
    output over any of them is refused (:func:`detservo.outputs.check_not_in_place`)."""

    format: str
    path: Path
    names: list[str]
    items: list[SourceItem]
    report: Report = field(default_factory=Report)
    inputs: list[Path] = field(default_factory=list)


def read_text(path: Path, what: str) -> str:
    """A UTF-8 text file (BOM tolerated); a file that is missing, unreadable, not UTF-8 or
    holds a NUL byte (so paths read from it are valid paths) raises DetservoError."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise DetservoError(f"{what} not found", where=path) from None
    except IsADirectoryError:
        raise DetservoError(f"{what} is a directory", where=path) from None
    except OSError as exc:
        raise DetservoError(f"{what} cannot be read: {exc.strerror}", where=path) from None
    except ValueError:  # a NUL byte in the path
        raise DetservoError(f"{what}: not a valid path", where=repr(str(path))) from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DetservoError(f"{what} is not UTF-8 text (byte {exc.start})", where=path) from None
    if "\0" in text:
        raise DetservoError(f"{what} is not text (a NUL byte at {data.index(0)})", where=path)
    return text


def check_names(names: list[str], where: str | Path, what: str = "class name") -> None:
    """Refuse an empty list, an empty, space-padded or unprintable name, or a name given twice."""
    if not names:
        raise DetservoError("no classes", where=where)
    first: dict[str, int] = {}
    for i, name in enumerate(names):
        if not name or name != name.strip() or not name.isprintable():
            raise DetservoError(
                f"{what} {name!r} (class {i}) is empty, has surrounding spaces or a "
                "control character",
                where=where,
            )
        if name in first:
            raise DetservoError(
                f"{what} '{name}' is given twice (classes {first[name]} and {i})", where=where
            )
        first[name] = i


def parse_label_file(path: Path, num_classes: int, item: SourceItem) -> None:
    """Parse a darknet/YOLO label file into ``item.boxes``; problems go to ``item.problems``.

    Each non-empty line is ``<class> <cx> <cy> <w> <h>``: an integer class id in
    [0, num_classes) and four normalised numbers in [0, 1], with w, h > 0. An
    empty file means an image without objects.
    """
    try:
        text = read_text(path, "label file")
    except DetservoError as exc:
        item.fail("bad-label-file", str(path), exc.problem)
        return
    for lineno, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        where = f"{path}:{lineno}"
        if len(fields) != 5:
            item.fail(
                "bad-label-line",
                where,
                f"label line has {len(fields)} fields, expected 5 (<class> <cx> <cy> <w> <h>)",
            )
            continue
        try:
            label = int(fields[0])
        except ValueError:
            item.fail("bad-label-line", where, f"class id '{fields[0]}' is not an integer")
            continue
        try:
            values = tuple(float(v) for v in fields[1:])
        except ValueError:
            item.fail("bad-label-line", where, "coordinates are not numbers")
            continue
        if not 0 <= label < num_classes:
            item.fail(
                "unknown-class",
                where,
                f"class id {label} is past the names list ({num_classes} classes: 0..{num_classes - 1})",
            )
            continue
        bad = [
            f"{n}={v:g}"
            for n, v in zip(("cx", "cy", "w", "h"), values, strict=True)
            if not (math.isfinite(v) and 0.0 <= v <= 1.0)
        ]
        if bad:
            item.fail(
                "coordinate-range", where, f"normalised coordinate {', '.join(bad)} outside [0, 1]"
            )
            continue
        if values[2] == 0 or values[3] == 0:
            item.fail("zero-size-box", where, f"zero-{'width' if values[2] == 0 else 'height'} box")
            continue
        item.boxes.append(SourceBox(where, label, values, normalised=True))  # type: ignore[arg-type]
