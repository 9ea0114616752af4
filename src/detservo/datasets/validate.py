"""``detservo data validate``: check a canonical dataset end to end.

Checks: every image decodes (with the size limit, and with the decoder's
complaints about corrupt data) and matches its record's width and height, which
are positive integers; every box is four numbers, finite, has positive area and
lies inside its image (up to the clip tolerance: a warning); class ids are known
integers; image and annotation ids are unique across splits; annotations point at
images of their split; no ``file_name`` escapes the dataset's ``images/`` folder,
also through a symbolic link; no image appears twice (by path or by content hash);
every split has the categories of ``dataset.yaml``; ``area`` is a number and
``iscrowd`` is 0 or 1. (JSON's ``true`` is not a number.) An annotation file whose
records cannot be indexed (no integer ids, a record that is not an object) is
refused by :func:`detservo.datasets.canonical.load` before any of this.
"""

from __future__ import annotations

import math
from pathlib import Path

from detservo.datasets.boxes import xywh_to_xyxy
from detservo.datasets.canonical import Dataset, categories, load, safe_relpath
from detservo.datasets.checks import (
    check_box,
    check_image,
    is_four_numbers,
    is_int,
    is_number,
    link_outside,
    parallel_map,
)
from detservo.datasets.imageio import MAX_PIXELS
from detservo.datasets.report import Report
from detservo.progress import track


def validate(root: str | Path, max_pixels: int = MAX_PIXELS, workers: int | None = None) -> Report:
    """Validate the dataset at ``root``; returns the report (``report.ok`` is False on errors)."""
    dataset = load(root)
    return validate_dataset(dataset, max_pixels, workers)


def validate_dataset(
    dataset: Dataset, max_pixels: int = MAX_PIXELS, workers: int | None = None
) -> Report:
    report = Report()
    root = dataset.root
    for c in dataset.spec.classes:
        if c.width is None or c.height is None:
            report.note(
                "no-size",
                "dataset.yaml",
                f"class '{c.name}' has no width/height (metres): fine for training, but the "
                "servo triangulates from them; add them before training a model for a robot",
            )
    want_cats = [(c["id"], c["name"]) for c in categories(dataset.spec)]
    n_classes = len(want_cats)
    image_ids: dict[int, str] = {}
    ann_ids: dict[int, str] = {}
    by_path: dict[str, str] = {}
    jobs: list[tuple[str, dict, Path]] = []
    n_images = n_anns = 0
    images_dir = (root / "images").resolve()
    for split_name, split in dataset.splits.items():
        ann_file = f"annotations/{split_name}.json"
        got = [(c.get("id"), c.get("name")) for c in split.categories]
        if got != want_cats:
            report.error(
                "categories", ann_file, f"categories {got} differ from dataset.yaml's {want_cats}"
            )
        records = {}
        sizes_ok: set[int] = {rec["id"] for rec in split.images}
        for k, rec in enumerate(split.images):
            where = f"{ann_file}: images[{k}] (id {rec.get('id')})"
            n_images += 1
            iid = rec.get("id")
            if iid in image_ids:
                report.error(
                    "duplicate-id", where, f"image id {iid} already used at {image_ids[iid]}"
                )
            image_ids[iid] = where
            records[iid] = rec
            bad = [
                f"{key} {rec.get(key)!r}"
                for key in ("width", "height")
                if not (is_int(rec.get(key)) and rec[key] > 0)
            ]
            if bad:
                report.error("bad-field", where, f"{' and '.join(bad)}: not a positive integer")
                sizes_ok.discard(iid)
            rel = (
                safe_relpath(rec.get("file_name", ""))
                if isinstance(rec.get("file_name"), str)
                else None
            )
            if rel is None:
                report.error(
                    "unsafe-path",
                    where,
                    f"file_name {rec.get('file_name')!r} is absolute or leaves the dataset folder",
                )
                continue
            if rel.lower() in by_path:
                report.error(
                    "duplicate-image",
                    where,
                    f"'{rel}' is listed twice (first at {by_path[rel.lower()]})",
                )
                continue
            by_path[rel.lower()] = where
            outside = link_outside(images_dir, rel, "the dataset's images/ folder")
            if outside:
                report.error("unsafe-path", where, f"images/{rel} {outside}")
                continue
            jobs.append((where, rec, root / "images" / rel))
        for k, ann in enumerate(split.annotations):
            where = f"{ann_file}: annotations[{k}] (id {ann.get('id')})"
            n_anns += 1
            aid = ann.get("id")
            if aid in ann_ids:
                report.error(
                    "duplicate-id", where, f"annotation id {aid} already used at {ann_ids[aid]}"
                )
            ann_ids[aid] = where
            rec = records.get(ann.get("image_id"))
            if rec is None:
                report.error(
                    "dangling-annotation",
                    where,
                    f"image_id {ann.get('image_id')} is not an image of split '{split_name}'",
                )
                continue
            cid = ann.get("category_id")
            if not is_int(cid) or not 0 <= cid < n_classes:
                why = "is not an integer" if not is_int(cid) else "is not a class"
                report.error(
                    "unknown-class", where, f"category_id {cid!r} {why} (0..{n_classes - 1})"
                )
            bbox = ann.get("bbox")
            if not is_four_numbers(bbox):
                report.error("bad-box", where, f"bbox must be 4 numbers, got {bbox!r}")
                continue
            if ann["image_id"] not in sizes_ok:
                result = None  # the image's size is unusable (reported above)
            else:
                result = check_box(xywh_to_xyxy(bbox)[0], rec["width"], rec["height"])
            if result is None:
                pass
            elif result.problem:
                report.error("bad-box", where, result.problem)
            elif result.clipped_by > 0:
                report.warning(
                    "box-needs-clipping",
                    where,
                    f"box extends {result.clipped_by:.2f} px past the image border",
                )
            if "iscrowd" not in ann:
                report.error("missing-field", where, "no 'iscrowd'")
            elif not is_int(ann["iscrowd"]) or ann["iscrowd"] not in (0, 1):
                report.error("bad-field", where, f"iscrowd must be 0 or 1, got {ann['iscrowd']!r}")
            area = ann.get("area")
            if not is_number(area):
                report.error("missing-field", where, "no numeric 'area'")
            elif (
                not math.isclose(area, bbox[2] * bbox[3], rel_tol=1e-6, abs_tol=1e-6)
                and "segmentation" not in ann
            ):
                report.warning(
                    "area-mismatch", where, f"area {area:g} differs from w*h {bbox[2] * bbox[3]:g}"
                )
    checks = track(
        parallel_map(lambda job: check_image(job[2], max_pixels), jobs, workers),
        "validating images",
        total=len(jobs),
    )
    by_digest: dict[str, str] = {}
    for (where, rec, _path), check in zip(jobs, checks, strict=True):
        if check.problem:
            report.error("bad-image", where, f"images/{rec['file_name']}: {check.problem}")
            continue
        info = check.info
        for conv in info.conversions:
            report.note(
                f"converted-{conv}",
                f"images/{rec['file_name']}",
                f"{conv} image decoded to 8-bit RGB",
            )
        if not all(is_int(rec.get(k)) and rec[k] > 0 for k in ("width", "height")):
            pass  # reported as a bad field above
        elif (rec["width"], rec["height"]) != (info.width, info.height):
            report.error(
                "size-mismatch",
                where,
                f"record says {rec.get('width')} x {rec.get('height')} but the image is {info.size_text()}",
            )
        if check.digest in by_digest:
            report.error(
                "duplicate-image", where, f"same image content as {by_digest[check.digest]}"
            )
        else:
            by_digest[check.digest] = where
    report.stats = {
        "splits": len(dataset.splits),
        "images": n_images,
        "annotations": n_anns,
        "classes": n_classes,
    }
    return report
