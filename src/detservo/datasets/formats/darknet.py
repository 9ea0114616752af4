"""darknet (AlexeyAB) layout.

``obj.data`` is ``key = value`` lines::

    classes = 3
    train = data/train.txt
    valid = data/valid.txt
    names = data/obj.names

The list files hold one image path a line; each image has its labels in a ``.txt``
of the same stem beside it (or under the ``images`` -> ``labels`` rule), lines
``<class> <cx> <cy> <w> <h>`` normalised to the image size.

Relative paths are resolved against the folder of ``obj.data`` and then its parent
(darknet resolves them against its working folder, which in the AlexeyAB layout is
the parent of ``data/``); the first existing file wins. Splits: ``train`` -> train,
``valid`` -> val, ``test`` (if present) -> test.

A folder without ``obj.data`` is read as many darknet data sets are shared: one names
file at its top (``obj.names``, or its only ``*.names``) and every image below it, at
any depth, with its label file beside it; all images go to the split ``all`` (split
them with ``detservo data split``), each named by its path inside the folder.
"""

from __future__ import annotations

import itertools
from pathlib import Path, PurePosixPath

from detservo.datasets.boxes import xywh_to_xyxy, xyxy_to_cxcywhn
from detservo.datasets.canonical import Dataset
from detservo.datasets.imageio import image_files
from detservo.datasets.source import (
    Source,
    SourceItem,
    check_names,
    parse_label_file,
    read_text,
)
from detservo.errors import DetservoError

SPLIT_KEYS = {"train": "train", "valid": "val", "test": "test"}
DARKNET_IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")  # what darknet reads without OpenCV
EXPORT_KEYS = {"train": "train", "val": "valid", "test": "test", "all": "train"}


def read_obj_data(path: Path) -> dict[str, str]:
    entries: dict[str, str] = {}
    for lineno, line in enumerate(read_text(path, "obj.data").splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if "=" not in line:
            raise DetservoError(f"expected 'key = value', got '{line}'", where=f"{path}:{lineno}")
        key, value = (s.strip() for s in line.split("=", 1))
        entries[key] = value
    return entries


def read_names(path: Path) -> list[str]:
    """The class names of a names file: one a line, blank lines skipped, each name once."""
    names: list[str] = []
    line_of: dict[str, int] = {}
    for lineno, line in enumerate(read_text(path, "names file").splitlines(), start=1):
        name = line.strip()
        if not name:
            continue
        if name in line_of:
            raise DetservoError(
                f"class name '{name}' is listed twice (lines {line_of[name]} and {lineno})",
                where=f"{path}:{lineno}",
            )
        line_of[name] = lineno
        names.append(name)
    if not names:
        raise DetservoError("names file lists no classes", where=path)
    check_names(names, path)
    return names


def _resolve(value: str, bases: list[Path]) -> Path:
    p = Path(value)
    if p.is_absolute():
        return p
    for base in bases:
        if (base / p).exists():
            return base / p
    return bases[0] / p


def label_path_for(image: Path) -> Path:
    """The label file of an image: same stem, ``.txt``, beside it; else images/ -> labels/."""
    beside = image.with_suffix(".txt")
    if beside.exists():
        return beside
    parts = list(image.parts)
    for i in range(len(parts) - 1, -1, -1):
        if parts[i] in ("images", "JPEGImages"):
            parts[i] = "labels"
            alt = Path(*parts).with_suffix(".txt")
            if alt.exists():
                return alt
            break
    return beside


def read(src: Path) -> Source:
    """Parse an obj.data (or a folder holding one, or a folder of labelled images with a
    names file) into a :class:`Source`."""
    if src.is_dir() and not (src / "obj.data").exists():
        return read_folder(src)
    obj = src / "obj.data" if src.is_dir() else src
    entries = read_obj_data(obj)
    bases = [obj.parent.resolve(), obj.parent.resolve().parent]
    if "names" not in entries:
        raise DetservoError("no 'names' entry", where=obj)
    names_path = _resolve(entries["names"], bases)
    if not names_path.is_file():
        raise DetservoError(
            f"names file '{entries['names']}' not found (looked in {bases[0]} and {bases[1]})",
            where=obj,
        )
    names = read_names(names_path)
    if "classes" in entries:
        try:
            declared = int(entries["classes"])
        except ValueError:
            raise DetservoError(
                f"'classes = {entries['classes']}' is not an integer", where=obj
            ) from None
        if declared != len(names):
            raise DetservoError(
                f"classes = {declared} but {names_path.name} lists {len(names)} names", where=obj
            )
    source = Source("darknet", obj, names, [], inputs=[obj, names_path])
    listed = [k for k in SPLIT_KEYS if k in entries]
    if not listed:
        raise DetservoError("no 'train' or 'valid' entry", where=obj)
    for key in listed:
        list_path = _resolve(entries[key], bases)
        text = read_text(list_path, f"image list '{entries[key]}'")
        source.inputs.append(list_path)
        for lineno, line in enumerate(text.splitlines(), start=1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            image = _resolve(line, [*bases, list_path.parent.resolve()])
            item = SourceItem(
                SPLIT_KEYS[key], image, _dataset_name(image, bases), f"{list_path}:{lineno}"
            )
            _read_labels(source, item)
    return source


def read_folder(root: Path) -> Source:
    """A folder of labelled images and one names file, without obj.data (module doc)."""
    names_path = root / "obj.names"
    if not names_path.is_file():
        candidates = sorted(root.glob("*.names"))
        if len(candidates) != 1:
            found = ", ".join(p.name for p in candidates) or "none"
            raise DetservoError(
                "no obj.data here, and no single names file to read the classes from "
                f"(obj.names or one *.names; found: {found})",
                where=root,
            )
        names_path = candidates[0]
    names = read_names(names_path)
    base = root.resolve()
    images = image_files(root, DARKNET_IMAGE_SUFFIXES)
    if not images:
        raise DetservoError(
            f"no images ({', '.join(DARKNET_IMAGE_SUFFIXES)}) in this folder or below it",
            where=root,
        )
    source = Source("darknet", root, names, [], inputs=[root, names_path])
    for image in images:
        rel = image.relative_to(root).as_posix()
        if not image.resolve().is_relative_to(base):
            raise DetservoError(f"is a link to {image.resolve()}, outside {base}", where=image)
        _read_labels(source, SourceItem("all", image, rel, str(image)))
    return source


def _read_labels(source: Source, item: SourceItem) -> None:
    """Parse ``item``'s label file into it and add it to ``source``; an image without
    one is an image without objects (as darknet reads it), with a warning."""
    label_path = label_path_for(item.image)
    if label_path.is_file():
        parse_label_file(label_path, len(source.names), item)
        source.inputs.append(label_path)
    elif item.image.exists():
        source.report.warning(
            "missing-label-file",
            label_path,
            "no label file: imported as an image without objects",
        )
    source.items.append(item)


def _dataset_name(image: Path, bases: list[Path]) -> str:
    for base in bases:
        try:
            return image.resolve().relative_to(base).as_posix()
        except ValueError:
            continue
    return f"external/{image.name}"


def write(dataset: Dataset, out: Path) -> None:
    """Write ``dataset`` in the AlexeyAB layout into folder ``out`` (which must be new).

    ``out/obj.data``, ``out/obj.names``, ``out/<train|valid|test>.txt`` with paths relative
    to ``out``, images under ``out/obj/`` with the label file beside each. An image named
    ``obj/rest`` goes to ``out/obj/rest`` (not ``obj/obj/rest``): :func:`read` names it
    ``obj/rest`` again, so a round trip through darknet leaves the paths as they are.
    """
    (out / "obj.names").write_text("".join(f"{n}\n" for n in dataset.class_names), encoding="utf-8")
    lines = [f"classes = {len(dataset.class_names)}"]
    used: set[str] = set()
    for split_name, split in dataset.splits.items():
        key = EXPORT_KEYS.get(split_name, split_name)
        listing = []
        for i, record in enumerate(split.images):
            rel = f"obj/{place(record['file_name'], 'obj', used)}"
            dst = out / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(split.image_path(i).read_bytes())
            dst.with_suffix(".txt").write_text(label_lines(split, i), encoding="utf-8")
            listing.append(rel)
        with open(out / f"{key}.txt", "a", encoding="utf-8") as f:
            f.write("".join(f"{p}\n" for p in listing))
        if f"{key} = {key}.txt" not in lines:
            lines.append(f"{key} = {key}.txt")
    lines += ["names = obj.names", "backup = backup/"]
    (out / "obj.data").write_text("\n".join(lines) + "\n", encoding="utf-8")


def place(file_name: str, folder: str, used: set[str]) -> str:
    """Where an exporter puts image ``file_name`` inside ``folder``, relative to it.

    A leading ``folder/`` is dropped (the importers add it back), so that export then
    import is a fixed point instead of nesting ``folder/folder/...`` deeper each time.
    The path without its suffix (which names the label file) stays unique,
    case-insensitively, among ``used``, which is updated: on a clash the full name is
    used, else a ``_1``, ``_2``... suffix is added to the stem.
    """
    path = PurePosixPath(file_name)
    inside = len(path.parts) > 1 and path.parts[0] == folder
    stripped = str(path.relative_to(folder)) if inside else file_name
    numbered = (f"{path.with_suffix('')}_{k}{path.suffix}" for k in itertools.count(1))
    for candidate in itertools.chain((stripped, file_name), numbered):
        key = str(PurePosixPath(candidate).with_suffix("")).lower()
        if key not in used:
            used.add(key)
            return candidate
    raise AssertionError("unreachable")


def label_lines(split, index: int) -> str:
    """darknet/YOLO label text for one image (crowd regions are left out)."""
    record = split.images[index]
    anns = [a for a in split.annotations_of(record["id"]) if not a.get("iscrowd", 0)]
    if not anns:
        return ""
    norm = xyxy_to_cxcywhn(
        xywh_to_xyxy([a["bbox"] for a in anns]), record["width"], record["height"]
    )
    return "".join(
        f"{a['category_id']} {v[0]:.10g} {v[1]:.10g} {v[2]:.10g} {v[3]:.10g}\n"
        for a, v in zip(anns, norm, strict=True)
    )
