"""YOLO (Ultralytics) layout.

``data.yaml``::

    path: .                 # dataset root, relative to data.yaml's folder (default: that folder)
    train: images/train     # a folder of images, a .txt list of images, or a list of these
    val: images/val
    test: images/test       # optional
    names: [workpiece, conveyor, slide]   # or {0: workpiece, 1: conveyor, 2: slide}

Labels are found by the Ultralytics rule: the last ``images`` path component
becomes ``labels`` and the suffix ``.txt``; lines as in darknet. An image without
a label file is a background image (imported without objects, with a warning).

An image found in a split folder is named ``<split>/<path inside the folder>`` in
the canonical dataset (one listed in a ``.txt`` file: its path from ``path``, a
leading ``images/`` dropped), and :func:`write` puts an image named
``<split>/...`` back at ``images/<split>/...``: export and import are inverse, so
a round trip through YOLO leaves the paths as they are.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from detservo.config import parse_yaml
from detservo.datasets.canonical import Dataset
from detservo.datasets.checks import is_int
from detservo.datasets.formats.darknet import label_lines, place
from detservo.datasets.imageio import image_files
from detservo.datasets.source import (
    Source,
    SourceItem,
    check_names,
    parse_label_file,
    read_text,
)
from detservo.errors import DetservoError

SPLITS = ("train", "val", "test")


def label_path_for(image: Path) -> Path:
    parts = list(image.parts)
    for i in range(len(parts) - 2, -1, -1):
        if parts[i] == "images":
            parts[i] = "labels"
            return Path(*parts).with_suffix(".txt")
    return image.with_suffix(".txt")


def _names(value, where: Path) -> list[str]:
    if isinstance(value, list):
        if not all(isinstance(n, str) for n in value):
            raise DetservoError("'names' must be a list of strings", where=where)
        names = list(value)
    elif isinstance(value, dict):
        keys: dict[int, object] = {}
        for k, v in value.items():
            if is_int(k):
                key = k
            elif isinstance(k, str) and k.strip().isdecimal():
                key = int(k)
            else:
                raise DetservoError(
                    f"'names' keys must be integer class ids, got {k!r}", where=where
                )
            if key in keys:
                raise DetservoError(f"'names' gives class id {key} twice", where=where)
            if not isinstance(v, (str, int)) or isinstance(v, bool):
                raise DetservoError(f"'names' entry {k!r}: {v!r} is not a name", where=where)
            keys[key] = v
        ids = sorted(keys)
        if ids != list(range(len(ids))):
            raise DetservoError(f"'names' ids must be 0..{len(ids) - 1} without gaps", where=where)
        names = [str(keys[k]) for k in ids]
    else:
        raise DetservoError("'names' must be a list of names or a {id: name} mapping", where=where)
    check_names(names, where)
    return names


def _is_path(value) -> bool:
    return isinstance(value, str) and "\0" not in value


def _paths(value, key: str, where: Path) -> list[str]:
    """A split entry as a list of paths: one string, or a list of strings."""
    paths = [value] if isinstance(value, str) else value
    if isinstance(paths, list) and paths and all(_is_path(v) for v in paths):
        return paths
    raise DetservoError(
        f"'{key}' must be a path or a list of paths, got {value!r}"[:200], where=where
    )


def read(src: Path) -> Source:
    """Parse a data.yaml (or a folder holding one) into a :class:`Source`."""
    yml = src / "data.yaml" if src.is_dir() else src
    data = parse_yaml(read_text(yml, "data.yaml"), yml)
    if not isinstance(data, dict):
        raise DetservoError("expected a mapping with 'names' and 'train'", where=yml)
    if "names" not in data:
        raise DetservoError("no 'names' entry", where=yml)
    names = _names(data["names"], yml)
    if "nc" in data:
        if not is_int(data["nc"]):
            raise DetservoError(f"nc must be an integer, got {data['nc']!r}", where=yml)
        if data["nc"] != len(names):
            raise DetservoError(
                f"nc = {data['nc']} but names lists {len(names)} classes", where=yml
            )
    path = data.get("path")
    if path is not None and not _is_path(path):
        raise DetservoError(f"'path' must be a folder (a string), got {path!r}", where=yml)
    root = Path(path or ".")
    if not root.is_absolute():
        root = (yml.parent / root).resolve()
    source = Source("yolo", yml, names, [], inputs=[yml])
    if not any(data.get(s) for s in SPLITS):
        raise DetservoError("no 'train', 'val' or 'test' entry", where=yml)
    for split in SPLITS:
        if not data.get(split):
            continue
        for entry in _paths(data[split], split, yml):
            for image, name, where in _images(root, entry, split, yml, source.inputs):
                item = SourceItem(split, image, name, where)
                label = label_path_for(image)
                if label.is_file():
                    parse_label_file(label, len(names), item)
                    source.inputs.append(label)
                elif image.exists():
                    source.report.warning(
                        "missing-label-file", label, "no label file: imported as a background image"
                    )
                source.items.append(item)
    return source


def _images(
    root: Path, entry: str, split: str, yml: Path, opened: list[Path]
) -> list[tuple[Path, str, str]]:
    """(image file, canonical name, where it is listed) of one split entry; the folder
    listed or the list file read is added to ``opened``."""
    path = Path(entry) if Path(entry).is_absolute() else root / entry
    if path.is_dir() or (path.suffix == ".txt" and path.is_file()):
        opened.append(path)
    if path.is_dir():
        files = image_files(path)
        return [(p, f"{split}/{p.relative_to(path).as_posix()}", str(p)) for p in files]
    if path.suffix == ".txt" and path.is_file():
        out = []
        for lineno, line in enumerate(read_text(path, "image list").splitlines(), start=1):
            line = line.strip()
            if line:
                p = Path(line)
                if not p.is_absolute():
                    p = (path.parent / p) if line.startswith("./") else (root / p)
                out.append((p, _listed_name(p, root), f"{path}:{lineno}"))
        return out
    raise DetservoError(
        f"split entry '{entry}' is neither a folder nor a .txt list ({path} not found)", where=yml
    )


def _listed_name(image: Path, root: Path) -> str:
    try:
        rel = image.resolve().relative_to(root).as_posix()
    except ValueError:
        return f"external/{image.name}"
    return rel.removeprefix("images/")


def write(dataset: Dataset, out: Path) -> None:
    """Write ``dataset`` in the Ultralytics layout: ``images/<split>/...``, ``labels/<split>/...``.

    An image named ``<split>/rest`` goes to ``images/<split>/rest`` (see the module doc);
    split ``all`` is written as ``train``.
    """
    splits = {}
    used: dict[str, set[str]] = {}
    for split_name, split in dataset.splits.items():
        target = "train" if split_name == "all" else split_name
        for i, record in enumerate(split.images):
            rel = place(record["file_name"], target, used.setdefault(target, set()))
            dst = out / "images" / target / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(split.image_path(i).read_bytes())
            lbl = out / "labels" / target / Path(rel).with_suffix(".txt")
            lbl.parent.mkdir(parents=True, exist_ok=True)
            lbl.write_text(label_lines(split, i), encoding="utf-8")
        splits[target] = f"images/{target}"
    data = {"path": ".", **splits, "names": dict(enumerate(dataset.class_names))}
    (out / "data.yaml").write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
