"""COCO instances JSON files plus an image root.

Each file becomes a split named from its file name (``instances_train2017.json``
-> train; ``val`` -> val; ``test`` -> test; a single file with none of these ->
all). ``file_name`` is resolved against the image root (default: the JSON's
folder) and must be a relative path that stays inside it. Category ids of any
numbering are mapped, in ascending id order, to class indices 0..N-1; files must
agree on the categories. Crowd annotations are kept with ``iscrowd = 1``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from detservo.datasets.canonical import Dataset, safe_relpath
from detservo.datasets.checks import is_four_numbers
from detservo.datasets.source import Source, SourceBox, SourceItem, read_text
from detservo.errors import DetservoError


def split_name(path: Path, n_files: int) -> str:
    stem = path.stem.lower()
    for key, split in (("train", "train"), ("val", "val"), ("test", "test")):
        if key in stem:
            return split
    if n_files == 1:
        return "all"
    raise DetservoError(
        "cannot tell the split from the file name (want train, val or test in it)", where=path
    )


def _load(path: Path) -> dict:
    try:
        data = json.loads(read_text(path, "COCO file"))
    except json.JSONDecodeError as exc:
        raise DetservoError(f"invalid JSON at line {exc.lineno}: {exc.msg}", where=path) from None
    if not isinstance(data, dict):
        raise DetservoError("expected a JSON object", where=path)
    for key in ("images", "annotations", "categories"):
        if not isinstance(data.get(key), list):
            raise DetservoError(f"no '{key}' list (is this a COCO instances file?)", where=path)
    return data


def read(files: list[Path], image_root: Path | None = None) -> Source:
    """Parse one or more COCO instances files into a :class:`Source`."""
    loaded = [(f, _load(f)) for f in files]
    splits = [split_name(f, len(files)) for f in files]
    for i, s in enumerate(splits):
        if s in splits[:i]:
            raise DetservoError(f"two files map to split '{s}'", where=files[i])
    categories: dict[int, str] = {}
    for path, data in loaded:
        for k, cat in enumerate(data["categories"]):
            where = f"{path}: categories[{k}]"
            if (
                not isinstance(cat, dict)
                or not isinstance(cat.get("id"), int)
                or not isinstance(cat.get("name"), str)
            ):
                raise DetservoError(
                    "category needs an integer 'id' and a string 'name'", where=where
                )
            if categories.get(cat["id"], cat["name"]) != cat["name"]:
                raise DetservoError(
                    f"category id {cat['id']} is '{cat['name']}' here but '{categories[cat['id']]}' in another file",
                    where=where,
                )
            categories[cat["id"]] = cat["name"]
    if not categories:
        raise DetservoError("no categories", where=files[0])
    ids = sorted(categories)
    index = {cid: i for i, cid in enumerate(ids)}
    source = Source("coco", files[0], [categories[c] for c in ids], [])
    for (path, data), split in zip(loaded, splits, strict=True):
        root = (image_root or path.parent).resolve()
        items: dict[int, SourceItem] = {}
        for k, rec in enumerate(data["images"]):
            where = f"{path}: images[{k}]"
            if not isinstance(rec, dict) or not isinstance(rec.get("id"), int):
                raise DetservoError("image record needs an integer 'id'", where=where)
            where = f"{where} (id {rec['id']})"
            if rec["id"] in items:
                raise DetservoError(
                    f"duplicate image id {rec['id']} (first at {items[rec['id']].where})",
                    where=where,
                )
            name = rec.get("file_name")
            rel = safe_relpath(name) if isinstance(name, str) else None
            item = SourceItem(split, root / (rel or "invalid"), rel or "invalid", where)
            items[rec["id"]] = item
            source.items.append(item)
            if rel is None:
                item.fail(
                    "unsafe-path", where, f"file_name {name!r} is absolute or leaves the image root"
                )
                continue
            w, h = rec.get("width"), rec.get("height")
            if isinstance(w, int) and isinstance(h, int):
                item.declared_size = (w, h)
        seen_ann: set[int] = set()
        for k, ann in enumerate(data["annotations"]):
            where = f"{path}: annotations[{k}]"
            if not isinstance(ann, dict):
                raise DetservoError("annotation must be an object", where=where)
            where = f"{where} (id {ann.get('id')})"
            if ann.get("id") in seen_ann:
                raise DetservoError(f"duplicate annotation id {ann.get('id')}", where=where)
            seen_ann.add(ann.get("id"))
            item = items.get(ann.get("image_id"))
            if item is None:
                raise DetservoError(
                    f"image_id {ann.get('image_id')} names no image record", where=where
                )
            cid = ann.get("category_id")
            if cid not in index:
                item.fail("unknown-class", where, f"category_id {cid} is not among the categories")
                continue
            bbox = ann.get("bbox")
            if not is_four_numbers(bbox):
                item.fail("bad-box", where, f"bbox must be 4 numbers [x, y, w, h], got {bbox!r}")
                continue
            if not all(math.isfinite(v) for v in bbox):
                item.fail("bad-box", where, "bbox has a non-finite value")
                continue
            if bbox[2] <= 0 or bbox[3] <= 0:
                item.fail(
                    "zero-size-box",
                    where,
                    f"bbox has zero or negative size ({bbox[2]:g} x {bbox[3]:g})",
                )
                continue
            item.boxes.append(
                SourceBox(
                    where,
                    index[cid],
                    tuple(float(v) for v in bbox),
                    False,
                    int(bool(ann.get("iscrowd", 0))),
                )
            )
    if ids != list(range(len(ids))):
        source.report.note(
            "category-ids-remapped", files[0], f"category ids {ids} mapped to 0..{len(ids) - 1}"
        )
    return source


def write(dataset: Dataset, out: Path) -> None:
    """Write ``out/annotations/instances_<split>.json`` and ``out/images/...``."""
    (out / "annotations").mkdir(parents=True)
    for split_name, split in dataset.splits.items():
        for i, record in enumerate(split.images):
            dst = out / "images" / record["file_name"]
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(split.image_path(i).read_bytes())
        with open(out / "annotations" / f"instances_{split_name}.json", "w", encoding="utf-8") as f:
            json.dump(split.to_coco(), f)
