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
"""

from __future__ import annotations

from pathlib import Path

import yaml

from detservo.datasets.canonical import Dataset
from detservo.datasets.formats.darknet import label_lines
from detservo.datasets.imageio import IMAGE_SUFFIXES
from detservo.datasets.source import Source, SourceItem, parse_label_file, read_text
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
    if isinstance(value, list) and all(isinstance(n, str) for n in value):
        return value
    if isinstance(value, dict):
        try:
            ids = sorted(int(k) for k in value)
        except (TypeError, ValueError):
            raise DetservoError("'names' keys must be integer class ids", where=where) from None
        if ids != list(range(len(ids))):
            raise DetservoError(f"'names' ids must be 0..{len(ids) - 1} without gaps", where=where)
        return [str(value[k] if k in value else value[str(k)]) for k in ids]
    raise DetservoError("'names' must be a list of names or a {id: name} mapping", where=where)


def read(src: Path) -> Source:
    """Parse a data.yaml (or a folder holding one) into a :class:`Source`."""
    yml = src / "data.yaml" if src.is_dir() else src
    try:
        data = yaml.safe_load(read_text(yml, "data.yaml"))
    except yaml.YAMLError as exc:
        raise DetservoError(f"invalid YAML: {getattr(exc, 'problem', exc)}", where=yml) from None
    if not isinstance(data, dict):
        raise DetservoError("expected a mapping with 'names' and 'train'", where=yml)
    if "names" not in data:
        raise DetservoError("no 'names' entry", where=yml)
    names = _names(data["names"], yml)
    if "nc" in data and int(data["nc"]) != len(names):
        raise DetservoError(f"nc = {data['nc']} but names lists {len(names)} classes", where=yml)
    root = Path(data.get("path") or ".")
    if not root.is_absolute():
        root = (yml.parent / root).resolve()
    source = Source("yolo", yml, names, [])
    if not any(data.get(s) for s in SPLITS):
        raise DetservoError("no 'train', 'val' or 'test' entry", where=yml)
    for split in SPLITS:
        entries = data.get(split)
        if not entries:
            continue
        for entry in entries if isinstance(entries, list) else [entries]:
            for image, where in _images(root, str(entry), yml):
                try:
                    name = image.resolve().relative_to(root).as_posix()
                except ValueError:
                    name = f"external/{image.name}"
                item = SourceItem(split, image, name, where)
                label = label_path_for(image)
                if label.is_file():
                    parse_label_file(label, len(names), item)
                elif image.exists():
                    source.report.warning(
                        "missing-label-file", label, "no label file: imported as a background image"
                    )
                source.items.append(item)
    return source


def _images(root: Path, entry: str, yml: Path) -> list[tuple[Path, str]]:
    path = Path(entry) if Path(entry).is_absolute() else root / entry
    if path.is_dir():
        files = sorted(p for p in path.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
        return [(p, str(p)) for p in files]
    if path.suffix == ".txt" and path.is_file():
        out = []
        for lineno, line in enumerate(read_text(path, "image list").splitlines(), start=1):
            line = line.strip()
            if line:
                p = Path(line)
                if not p.is_absolute():
                    p = (path.parent / p) if line.startswith("./") else (root / p)
                out.append((p, f"{path}:{lineno}"))
        return out
    raise DetservoError(
        f"split entry '{entry}' is neither a folder nor a .txt list ({path} not found)", where=yml
    )


def write(dataset: Dataset, out: Path) -> None:
    """Write ``dataset`` in the Ultralytics layout: ``images/<split>/...``, ``labels/<split>/...``."""
    splits = {}
    for split_name, split in dataset.splits.items():
        target = "train" if split_name == "all" else split_name
        for i, record in enumerate(split.images):
            dst = out / "images" / target / record["file_name"]
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(split.image_path(i).read_bytes())
            lbl = out / "labels" / target / Path(record["file_name"]).with_suffix(".txt")
            lbl.parent.mkdir(parents=True, exist_ok=True)
            lbl.write_text(label_lines(split, i), encoding="utf-8")
        splits[target] = f"images/{target}"
    data = {"path": ".", **splits, "names": dict(enumerate(dataset.class_names))}
    (out / "data.yaml").write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
