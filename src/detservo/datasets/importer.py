"""``detservo data import``: read a darknet, YOLO or COCO dataset, check it, write it canonical.

Every image is read and decoded (the checks of :mod:`detservo.datasets.checks`),
every box converted to pixels and checked against its image. A record with any
error is refused; by default the whole import is then refused and nothing is
written. With ``skip_bad`` the good records are imported and each skipped one is
reported with its file and reason. The output is written atomically.
"""

from __future__ import annotations

import shlex
import sys
from datetime import UTC, datetime
from pathlib import Path

from detservo.datasets.boxes import cxcywhn_to_xyxy, xywh_to_xyxy
from detservo.datasets.canonical import DatasetWriter
from detservo.datasets.checks import check_box, check_image, parallel_map
from detservo.datasets.formats import coco, darknet, yolo
from detservo.datasets.imageio import MAX_PIXELS
from detservo.datasets.report import DatasetInvalid, Finding, Report
from detservo.datasets.source import Source, SourceItem
from detservo.datasets.spec import DatasetSpec
from detservo.errors import DetservoError
from detservo.outputs import check_not_in_place
from detservo.progress import track

FORMATS = ("darknet", "yolo", "coco")


def read_source(src: list[Path], fmt: str, image_root: Path | None = None) -> Source:
    if fmt not in FORMATS:
        raise DetservoError(f"unknown format '{fmt}' (formats: {', '.join(FORMATS)})")
    for p in src:
        if not p.exists():
            raise DetservoError("not found", where=p)
    if fmt == "coco":
        files = [f for p in src for f in (sorted(p.glob("*.json")) if p.is_dir() else [p])]
        if not files:
            raise DetservoError("no COCO .json files", where=src[0])
        return coco.read(files, image_root)
    if len(src) != 1:
        raise DetservoError(
            f"{fmt} import takes one source (an {'obj.data' if fmt == 'darknet' else 'data.yaml'} or its folder)"
        )
    return darknet.read(src[0]) if fmt == "darknet" else yolo.read(src[0])


def check_source(
    source: Source, max_pixels: int = MAX_PIXELS, workers: int | None = None
) -> tuple[Report, list[SourceItem], list]:
    """Check every item; returns the report, the good items and their (boxes, labels, iscrowd)."""
    report = Report(findings=list(source.report.findings))
    first_by_path: dict[Path, SourceItem] = {}
    unique: list[SourceItem] = []
    for item in source.items:
        key = item.image.resolve() if item.image.exists() else item.image
        if key in first_by_path:
            item.fail(
                "duplicate-image",
                item.where,
                f"image '{item.image}' is listed twice (first at {first_by_path[key].where})",
            )
        else:
            first_by_path[key] = item
            unique.append(item)
    checks = dict(
        zip(
            [id(i) for i in unique],
            track(
                parallel_map(lambda it: check_image(it.image, max_pixels), unique, workers),
                "checking images",
                total=len(unique),
            ),
            strict=True,
        )
    )
    first_by_digest: dict[str, SourceItem] = {}
    good, targets = [], []
    for item in source.items:
        check = checks.get(id(item))
        boxes, labels, crowd = [], [], []
        if check is not None and not item.problems:
            if check.problem:
                item.fail("bad-image", item.where, f"image '{item.image}': {check.problem}")
            else:
                info = check.info
                for conv in info.conversions:
                    report.note(
                        f"converted-{conv}", item.image, f"{conv} image decoded to 8-bit RGB"
                    )
                if item.declared_size and item.declared_size != (info.width, info.height):
                    item.fail(
                        "size-mismatch",
                        item.where,
                        f"record says {item.declared_size[0]} x {item.declared_size[1]} but the image is {info.width} x {info.height}",
                    )
                if check.digest in first_by_digest:
                    item.fail(
                        "duplicate-image",
                        item.where,
                        f"same image content as {first_by_digest[check.digest].where}",
                    )
                else:
                    first_by_digest[check.digest] = item
                for box in item.boxes:
                    if box.normalised:
                        xyxy = cxcywhn_to_xyxy(box.values, info.width, info.height)[0]
                    else:
                        xyxy = xywh_to_xyxy(box.values)[0]
                    result = check_box(xyxy, info.width, info.height)
                    if result.problem:
                        item.fail("bad-box", box.where, result.problem)
                        continue
                    if result.clipped_by > 0:
                        report.warning(
                            "box-clipped",
                            box.where,
                            f"box clipped to the image border ({result.clipped_by:.2f} px)",
                        )
                    boxes.append(result.box)
                    labels.append(box.label)
                    crowd.append(box.iscrowd)
        for kind, where, message in item.problems:
            report.error(kind, where, message)
        if item.problems:
            reasons = "; ".join(m for _, _, m in item.problems)
            report.skipped.append(Finding("error", "skipped", item.where, reasons))
        else:
            good.append(item)
            targets.append((check.info, boxes, labels, crowd))
    report.stats = {
        "records": len(source.items),
        "good_records": len(good),
        "annotations": sum(len(t[1]) for t in targets),
    }
    return report, good, targets


def import_dataset(
    src: list[Path] | Path,
    fmt: str,
    out: Path,
    *,
    image_root: Path | None = None,
    skip_bad: bool = False,
    overwrite: bool = False,
    name: str | None = None,
    max_pixels: int = MAX_PIXELS,
    workers: int | None = None,
) -> Report:
    """Import ``src`` (format ``fmt``) into the canonical dataset ``out``; returns the report.

    Raises :class:`DatasetInvalid` (with the report) when there are errors and not ``skip_bad``.
    """
    sources = [Path(s) for s in (src if isinstance(src, list) else [src])]
    out = Path(out)
    if out.exists() and not overwrite:
        raise DetservoError("output exists (pass --overwrite to replace it)", where=out)
    source = read_source(sources, fmt, image_root)
    check_not_in_place(
        out, [*sources, image_root, *source.inputs, *(item.image for item in source.items)]
    )
    report, good, targets = check_source(source, max_pixels, workers)
    if report.errors and not skip_bad:
        raise DatasetInvalid(
            f"import refused: {len(report.errors)} error(s) in {len(report.skipped)} of {len(source.items)} "
            f"records; nothing written (--skip-bad imports the good records)",
            report,
            where=source.path,
        )
    if not good:
        raise DatasetInvalid("no good records to import", report, where=source.path)
    try:
        spec = DatasetSpec.from_names(
            name or out.name,
            source.names,
            source=f"{fmt}:{source.path.resolve()}",
            command=shlex.join(["detservo", *sys.argv[1:]]) if sys.argv else "",
            created=datetime.now(UTC).isoformat(timespec="seconds"),
            skipped_records=len(report.skipped),
        )
    except ValueError as exc:  # a class name DatasetSpec refuses
        raise DetservoError(str(exc), where=source.path) from None
    with DatasetWriter(out, spec, overwrite=overwrite) as writer:
        for item, (info, boxes, labels, crowd) in track(
            list(zip(good, targets, strict=True)), "writing"
        ):
            rel = writer.copy_image(item.image, item.name)
            writer.add_image(item.split, rel, info.width, info.height, boxes, labels, iscrowd=crowd)
    report.stats["images_written"] = len(good)
    return report
