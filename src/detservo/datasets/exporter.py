"""``detservo data export``: write a canonical dataset as darknet, YOLO or COCO (atomically).

Image files are copied byte for byte; boxes are converted from COCO pixels to
the target's convention (normalised centre-size for darknet and YOLO, written
with 10 significant digits so a round trip stays within 1e-9).
"""

from __future__ import annotations

from pathlib import Path

from detservo.atomic import atomic_dir
from detservo.datasets.canonical import load
from detservo.datasets.formats import coco, darknet, yolo
from detservo.errors import DetservoError
from detservo.outputs import check_not_in_place, dataset_folders

WRITERS = {"darknet": darknet.write, "yolo": yolo.write, "coco": coco.write}


def export_dataset(root: str | Path, fmt: str, out: str | Path, overwrite: bool = False) -> Path:
    """Export the dataset at ``root`` to ``out`` in format ``fmt``; returns ``out``."""
    if fmt not in WRITERS:
        raise DetservoError(f"unknown format '{fmt}' (formats: {', '.join(WRITERS)})")
    check_not_in_place(out, [root])
    dataset = load(root)
    check_not_in_place(out, dataset_folders(dataset))
    with atomic_dir(out, overwrite) as tmp:
        WRITERS[fmt](dataset, tmp)
    return Path(out)
