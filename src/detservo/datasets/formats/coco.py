"""COCO instances JSON files plus an image root.

Each file becomes a split named from its file name (``instances_train2017.json``
-> train; ``val`` -> val; ``test`` -> test; a single file with none of these ->
all). ``file_name`` is resolved against the image root (default: the JSON's
folder) and must be a relative path that stays inside it, also once symbolic
links are resolved. Category ids of any numbering are mapped, in ascending id
order, to class indices 0..N-1; category names are unique; files must agree on the
categories. Ids are integers (a JSON ``true`` is not one), ``bbox`` is four
numbers, ``iscrowd`` is 0 or 1 (crowd annotations are kept with ``iscrowd = 1``),
``width`` and ``height`` where given are positive integers. A record that breaks
the file's structure (an image without an integer id, an annotation whose id or
``image_id`` is not an integer) refuses the file; other problems refuse the record.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from detservo.config import parse_json
from detservo.datasets.canonical import Dataset, safe_relpath
from detservo.datasets.checks import is_four_numbers, is_int, link_outside
from detservo.datasets.source import Source, SourceBox, SourceItem, check_names, read_text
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
    data = parse_json(read_text(path, "COCO file"), path)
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
    id_of: dict[str, int] = {}
    for path, data in loaded:
        for k, cat in enumerate(data["categories"]):
            where = f"{path}: categories[{k}]"
            if (
                not isinstance(cat, dict)
                or not is_int(cat.get("id"))
                or not isinstance(cat.get("name"), str)
            ):
                raise DetservoError(
                    f"category needs an integer 'id' and a string 'name', got {cat!r}"[:200],
                    where=where,
                )
            if categories.get(cat["id"], cat["name"]) != cat["name"]:
                raise DetservoError(
                    f"category id {cat['id']} is '{cat['name']}' here but '{categories[cat['id']]}' earlier",
                    where=where,
                )
            if id_of.get(cat["name"], cat["id"]) != cat["id"]:
                raise DetservoError(
                    f"category name '{cat['name']}' is already used by id {id_of[cat['name']]}",
                    where=where,
                )
            categories[cat["id"]] = cat["name"]
            id_of[cat["name"]] = cat["id"]
    if not categories:
        raise DetservoError("no categories", where=files[0])
    ids = sorted(categories)
    index = {cid: i for i, cid in enumerate(ids)}
    check_names([categories[c] for c in ids], f"{files[0]}: categories", "category name")
    source = Source("coco", files[0], [categories[c] for c in ids], [], inputs=list(files))
    for (path, data), split in zip(loaded, splits, strict=True):
        root = (image_root or path.parent).resolve()
        items: dict[int, SourceItem] = {}
        for k, rec in enumerate(data["images"]):
            where = f"{path}: images[{k}]"
            if not isinstance(rec, dict):
                raise DetservoError("image record must be an object", where=where)
            if not is_int(rec.get("id")):
                raise DetservoError(
                    f"image record needs an integer 'id', got {rec.get('id')!r}", where=where
                )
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
            outside = link_outside(root, rel, f"the image root {root}")
            if outside:
                item.fail("unsafe-path", where, f"file_name '{rel}' {outside}")
                continue
            w, h = rec.get("width"), rec.get("height")
            bad = [
                f"{key} {v!r}"
                for key, v in (("width", w), ("height", h))
                if v is not None and not (is_int(v) and v > 0)
            ]
            if bad:
                item.fail("bad-record", where, f"{' and '.join(bad)}: not a positive integer")
            elif w is not None and h is not None:
                item.declared_size = (w, h)
        seen_ann: set[int] = set()
        for k, ann in enumerate(data["annotations"]):
            where = f"{path}: annotations[{k}]"
            if not isinstance(ann, dict):
                raise DetservoError("annotation must be an object", where=where)
            if not is_int(ann.get("id")):
                raise DetservoError(
                    f"annotation needs an integer 'id', got {ann.get('id')!r}", where=where
                )
            where = f"{where} (id {ann['id']})"
            if ann["id"] in seen_ann:
                raise DetservoError(f"duplicate annotation id {ann['id']}", where=where)
            seen_ann.add(ann["id"])
            image_id = ann.get("image_id")
            if not is_int(image_id):
                raise DetservoError(f"image_id {image_id!r} is not an integer", where=where)
            item = items.get(image_id)
            if item is None:
                raise DetservoError(f"image_id {image_id} names no image record", where=where)
            cid = ann.get("category_id")
            if not is_int(cid) or cid not in index:
                why = "is not among the categories" if is_int(cid) else "is not an integer"
                item.fail("unknown-class", where, f"category_id {cid!r} {why}")
                continue
            crowd = ann.get("iscrowd", 0)
            if not is_int(crowd) or crowd not in (0, 1):
                item.fail("bad-field", where, f"iscrowd must be 0 or 1, got {crowd!r}")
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
                    crowd,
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
