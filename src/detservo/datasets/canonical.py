"""The canonical dataset: COCO on disk, one annotation file per split.

Layout of a dataset directory ``DIR``::

    DIR/dataset.yaml             name, classes (with physical sizes), provenance
    DIR/images/...               image files, referenced by relative paths
    DIR/annotations/<split>.json COCO instances, one per split (train, val, test; or all)

Conventions: category id = class index in ``dataset.yaml`` (0-based, the same
number darknet and YOLO use); image and annotation ids are unique across all splits;
``bbox`` is COCO ``xywh`` in pixels; ``area`` = w * h; ``iscrowd`` is set. Records
may carry extra keys (synthetic data adds ``camera``, ``object``, ``visibility``,
``truncated``), which are kept on load and save.

In code, use :func:`load` and iterate a split::

    ds = detservo.datasets.load("datasets/rcll-synth")
    for sample in ds["train"]:
        sample.image   # HxWx3 uint8 RGB
        sample.boxes   # (N, 4) float64 xyxy pixels
        sample.labels  # (N,) int64 class indices
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from detservo.atomic import atomic_dir
from detservo.config import parse_json
from detservo.datasets.boxes import area, as_boxes, xywh_to_xyxy, xyxy_to_xywh
from detservo.datasets.checks import check_coco_structure
from detservo.datasets.imageio import read_rgb
from detservo.datasets.source import read_text
from detservo.datasets.spec import DatasetSpec
from detservo.errors import DetservoError

SPLIT_ORDER = ("train", "val", "test", "all")


@dataclass
class Sample:
    """One image with its targets. ``boxes`` are xyxy pixels, ``labels`` class indices."""

    image: np.ndarray
    boxes: np.ndarray
    labels: np.ndarray
    record: dict[str, Any]
    annotations: list[dict[str, Any]]


class Split:
    """One split's COCO records, with per-image access to boxes and labels."""

    def __init__(self, name: str, root: Path, coco: Mapping[str, Any]):
        self.name = name
        self.root = root
        self.images: list[dict[str, Any]] = list(coco.get("images", []))
        self.annotations: list[dict[str, Any]] = list(coco.get("annotations", []))
        self.categories: list[dict[str, Any]] = list(coco.get("categories", []))
        self.info: dict[str, Any] = dict(coco.get("info", {}))
        self._by_image: dict[int, list[dict[str, Any]]] = {img["id"]: [] for img in self.images}
        for ann in self.annotations:
            self._by_image.setdefault(ann["image_id"], []).append(ann)

    def __len__(self) -> int:
        return len(self.images)

    def __iter__(self) -> Iterator[Sample]:
        for i in range(len(self.images)):
            yield self.sample(i)

    def annotations_of(self, image_id: int) -> list[dict[str, Any]]:
        return self._by_image.get(image_id, [])

    def targets(self, index: int, include_crowd: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(boxes xyxy (N, 4) float64, labels (N,) int64) of the index-th image."""
        anns = [
            a
            for a in self.annotations_of(self.images[index]["id"])
            if include_crowd or not a.get("iscrowd", 0)
        ]
        boxes = xywh_to_xyxy([a["bbox"] for a in anns])
        labels = np.array([a["category_id"] for a in anns], dtype=np.int64)
        return boxes, labels

    def image_path(self, index: int) -> Path:
        return self.root / "images" / self.images[index]["file_name"]

    def read_image(self, index: int) -> np.ndarray:
        return read_rgb(self.image_path(index))

    def sample(self, index: int) -> Sample:
        """Image ``index`` as displayed (RGB) with its boxes (xyxy px) and labels; an image
        whose size is not its record's (a file replaced, or a record of an image's stored
        size where its EXIF orientation turns it) is refused: its boxes would not fit."""
        boxes, labels = self.targets(index)
        record = self.images[index]
        image = self.read_image(index)
        height, width = image.shape[:2]
        if (width, height) != (record.get("width"), record.get("height")):
            raise DetservoError(
                f"image {record.get('id')} is {width} x {height} as displayed, its record says "
                f"{record.get('width')} x {record.get('height')}: run detservo data validate, "
                "and import the source again",
                where=self.image_path(index),
            )
        return Sample(image, boxes, labels, record, self.annotations_of(record["id"]))

    def to_coco(self) -> dict[str, Any]:
        return {
            "info": self.info,
            "images": self.images,
            "annotations": self.annotations,
            "categories": self.categories,
        }


class Dataset:
    """A canonical dataset directory: the spec plus its splits (see module doc)."""

    def __init__(self, root: Path, spec: DatasetSpec, splits: dict[str, Split]):
        self.root = root
        self.spec = spec
        self.splits = splits

    @property
    def classes(self):
        return self.spec.classes

    @property
    def class_names(self) -> list[str]:
        return self.spec.names

    def __getitem__(self, split: str) -> Split:
        try:
            return self.splits[split]
        except KeyError:
            have = ", ".join(self.splits) or "none"
            raise DetservoError(f"no split '{split}' (splits: {have})", where=self.root) from None

    def get(self, split: str, default: Split | None = None) -> Split | None:
        return self.splits.get(split, default)

    def __contains__(self, split: str) -> bool:
        return split in self.splits

    def __repr__(self) -> str:
        parts = ", ".join(f"{k}={len(v)}" for k, v in self.splits.items())
        return f"Dataset({str(self.root)!r}, classes={self.class_names}, {parts})"

    def num_images(self) -> int:
        return sum(len(s) for s in self.splits.values())

    def write_splits(self, splits: Mapping[str, Mapping[str, Any]]) -> None:
        """Replace the annotation files by ``splits`` (COCO dicts), atomically."""
        with atomic_dir(self.root / "annotations", overwrite=True) as tmp:
            for name, coco in splits.items():
                _write_json(tmp / f"{name}.json", coco)
        self.splits = {n: Split(n, self.root, c) for n, c in splits.items()}


def load(root: str | os.PathLike) -> Dataset:
    """Open the canonical dataset at ``root`` (reads dataset.yaml and annotations/*.json)."""
    root = Path(root)
    spec_path = root / "dataset.yaml"
    if not spec_path.is_file():
        raise DetservoError(
            "not a detservo dataset (no dataset.yaml; import one with 'detservo data import')",
            where=root,
        )
    spec = DatasetSpec.load(spec_path)
    ann_dir = root / "annotations"
    files = sorted(ann_dir.glob("*.json")) if ann_dir.is_dir() else []
    if not files:
        raise DetservoError("no annotation files in annotations/", where=root)
    files.sort(key=lambda p: _split_key(p.stem))
    splits = {}
    for path in files:
        coco = parse_json(read_text(path, "annotation file"), path)
        check_coco_structure(coco, path)
        splits[path.stem] = Split(path.stem, root, coco)
    return Dataset(root, spec, splits)


def categories(spec: DatasetSpec) -> list[dict[str, Any]]:
    """COCO categories for a spec: id = class index."""
    return [
        {"id": i, "name": c.name, "supercategory": "object"} for i, c in enumerate(spec.classes)
    ]


def safe_relpath(name: str) -> str | None:
    """``name`` as a normalised relative POSIX path, or None if it is absolute or escapes."""
    if not name or "\\" in name or name.startswith("/") or (len(name) > 1 and name[1] == ":"):
        return None
    parts = PurePosixPath(name).parts
    if any(p in ("..", "") for p in parts) or not parts:
        return None
    return str(PurePosixPath(*[p for p in parts if p != "."]))


class DatasetWriter:
    """Writes a canonical dataset atomically.

    Everything goes to a hidden temporary folder beside ``out``; only when the
    ``with`` block ends without an exception is it renamed to ``out`` (replacing an
    existing dataset only if ``overwrite``). A failure or a kill leaves no half
    dataset at ``out``. Without ``overwrite`` an ``out`` that exists when the writer
    starts, or that another writer created while this one ran, is refused with a
    DetservoError and left as it is (:mod:`detservo.atomic`)::

        with DatasetWriter(out, spec) as w:
            name = w.copy_image(src_path, "train/img001.jpg")
            w.add_image("train", name, width, height, boxes_xyxy, labels)
    """

    def __init__(self, out: str | os.PathLike, spec: DatasetSpec, overwrite: bool = False):
        self.out = Path(out)
        self.spec = spec
        self.overwrite = overwrite
        if self.out.exists() and not overwrite:
            raise DetservoError("output exists (pass --overwrite to replace it)", where=self.out)
        self.splits: dict[str, dict[str, Any]] = {}
        self._next_image_id = 1
        self._next_ann_id = 1
        self._names: set[str] = set()
        self._atomic = None
        self.tmp: Path | None = None

    @property
    def images_dir(self) -> Path:
        assert self.tmp is not None, "use DatasetWriter in a with block"
        return self.tmp / "images"

    def __enter__(self) -> DatasetWriter:
        self._atomic = atomic_dir(self.out, self.overwrite)
        self.tmp = self._atomic.__enter__()
        self.images_dir.mkdir()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            try:
                self._write_annotations()
            except BaseException as error:
                self._atomic.__exit__(type(error), error, error.__traceback__)
                raise
        return bool(self._atomic.__exit__(exc_type, exc, tb))

    def reserve_name(self, name: str) -> str:
        """A unique relative image path derived from ``name`` (adds _1, _2... on clashes)."""
        rel = safe_relpath(name)
        if rel is None:
            raise DetservoError(f"image path '{name}' is absolute or leaves the dataset folder")
        stem, dot, suffix = rel.rpartition(".")
        candidate, k = rel, 1
        while candidate.lower() in self._names:
            candidate = f"{stem}_{k}{dot}{suffix}" if dot else f"{rel}_{k}"
            k += 1
        self._names.add(candidate.lower())
        return candidate

    def copy_image(self, src: str | os.PathLike, name: str) -> str:
        """Copy an image file byte for byte; returns its relative name in the dataset."""
        rel = self.reserve_name(name)
        dst = self.images_dir / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dst)
        return rel

    def add_image(
        self,
        split: str,
        file_name: str,
        width: int,
        height: int,
        boxes_xyxy=(),
        labels=(),
        record_extra: Mapping[str, Any] | None = None,
        annotation_extras: list[Mapping[str, Any]] | None = None,
        iscrowd=None,
    ) -> int:
        """Add an image record and its annotations to ``split``; returns the image id."""
        boxes = as_boxes(boxes_xyxy)
        labels = np.asarray(labels, dtype=np.int64).reshape(-1)
        if len(labels) != len(boxes):
            raise ValueError("boxes and labels differ in length")
        coco = self.splits.setdefault(split, {"images": [], "annotations": []})
        image_id = self._next_image_id
        self._next_image_id += 1
        record = {
            "id": image_id,
            "file_name": file_name,
            "width": int(width),
            "height": int(height),
        }
        record.update(record_extra or {})
        coco["images"].append(record)
        xywh = xyxy_to_xywh(boxes)
        areas = area(boxes)
        for k in range(len(boxes)):
            ann = {
                "id": self._next_ann_id,
                "image_id": image_id,
                "category_id": int(labels[k]),
                "bbox": [float(v) for v in xywh[k]],
                "area": float(areas[k]),
                "iscrowd": int(iscrowd[k]) if iscrowd is not None else 0,
            }
            if annotation_extras is not None:
                ann.update(annotation_extras[k])
            coco["annotations"].append(ann)
            self._next_ann_id += 1
        return image_id

    def _write_annotations(self) -> None:
        ann_dir = self.tmp / "annotations"
        ann_dir.mkdir()
        cats = categories(self.spec)
        for name in sorted(self.splits, key=_split_key):
            coco = self.splits[name]
            _write_json(
                ann_dir / f"{name}.json",
                {"info": {"dataset": self.spec.name, "split": name}, **coco, "categories": cats},
            )
        self.spec.save(self.tmp / "dataset.yaml")


COCO_IMAGE_KEYS = {"id", "file_name", "width", "height"}
COCO_ANNOTATION_KEYS = {"id", "image_id", "category_id", "bbox", "area", "iscrowd", "segmentation"}


def copy_split(
    writer: DatasetWriter, split: Split, prefix: str = "", class_map: list[int] | None = None
) -> int:
    """Copy a split's images untouched into the writer's split of the same name (with a
    progress bar): image bytes, records and annotation extras; ids are renumbered.
    ``prefix``: a folder put before each file name; ``class_map``: the writer's class index
    of each of the split's (None: the same). Returns the number of images copied."""
    from detservo.progress import track

    for i in track(range(len(split.images)), f"copy {split.name}"):
        record = split.images[i]
        name = writer.copy_image(split.image_path(i), f"{prefix}{record['file_name']}")
        anns = split.annotations_of(record["id"])
        writer.add_image(
            split.name,
            name,
            record["width"],
            record["height"],
            xywh_to_xyxy([a["bbox"] for a in anns]),
            [a["category_id"] if class_map is None else class_map[a["category_id"]] for a in anns],
            record_extra={k: v for k, v in record.items() if k not in COCO_IMAGE_KEYS},
            annotation_extras=[
                {k: v for k, v in a.items() if k not in COCO_ANNOTATION_KEYS} for a in anns
            ],
            iscrowd=[a.get("iscrowd", 0) for a in anns],
        )
    return len(split.images)


def _split_key(name: str) -> tuple[int, str]:
    return (SPLIT_ORDER.index(name) if name in SPLIT_ORDER else len(SPLIT_ORDER), name)


def _write_json(path: Path, data: Any) -> None:
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f, separators=(",", ":"))
