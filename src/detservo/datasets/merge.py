"""``detservo data merge``: pool canonical datasets into one, split by split.

The output has the first source's classes. Every other source's classes must each be one
of them, with the same name and physical sizes (the sizes travel into the handoff card, so
a pool that disagreed on them would triangulate wrongly); a source of fewer classes (RCLL
renders pooled into a dataset that also labels generic shapes) has its category ids
mapped to the first source's by name. Each split of the output holds that split of every source that has it
(train with train, val with val...), image bytes and records copied untouched and ids
renumbered. Images go under a folder named after their source (``SRC.name/...``; the
source's position is put before the name when two sources share a folder name), so no
two file names clash. ``dataset.yaml`` records the command and each source's name, path,
size and provenance.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from detservo.datasets.canonical import Dataset, DatasetWriter, copy_split, load
from detservo.datasets.spec import DatasetSpec
from detservo.errors import DetservoError
from detservo.outputs import check_not_in_place, dataset_folders


def _class_line_of(c) -> str:
    return f"{c.name} ({c.width} x {c.height} m)" if c.width or c.height else c.name


def _class_line(ds: Dataset) -> str:
    return ", ".join(_class_line_of(c) for c in ds.classes)


def class_map(first: Dataset, ds: Dataset) -> list[int]:
    """``ds``'s class index -> ``first``'s, by name; a one-line error naming the first class
    of ``ds`` that ``first`` lacks or sizes differently."""
    index = {c.name: k for k, c in enumerate(first.classes)}
    mapping = []
    for c in ds.classes:
        k = index.get(c.name)
        if k is None or first.classes[k] != c:
            raise DetservoError(
                f"class {_class_line_of(c)} is not one of {first.root}'s "
                f"[{_class_line(first)}] (each source's classes must be among the first "
                "source's, with the same sizes)",
                where=ds.root / "dataset.yaml",
            )
        mapping.append(k)
    return mapping


def source_folders(roots: Sequence[Path]) -> list[str]:
    """The folder each source's images go under: its folder name, or ``K-name`` (K its
    1-based position) when two sources share a name."""
    names = [r.name for r in roots]
    return [f"{k}-{n}" if names.count(n) > 1 else n for k, n in enumerate(names, start=1)]


def merge_datasets(
    sources: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    name: str | None = None,
    overwrite: bool = False,
) -> dict[str, int]:
    """Write ``out``: the split-by-split union of ``sources`` (module doc). Returns the
    images written per split."""
    if len(sources) < 2:
        raise DetservoError("give at least two datasets to merge")
    roots = [Path(s) for s in sources]
    resolved = [r.resolve() for r in roots]
    for k, r in enumerate(resolved):
        if r in resolved[:k]:
            raise DetservoError("dataset given twice", where=roots[k])
    check_not_in_place(out, roots)
    datasets = [load(r) for r in roots]
    check_not_in_place(out, [folder for ds in datasets for folder in dataset_folders(ds)])
    maps = [class_map(datasets[0], ds) for ds in datasets]
    folders = source_folders(roots)
    spec = DatasetSpec(
        name or Path(out).name,
        datasets[0].spec.classes,
        {
            "source": "detservo data merge",
            "command": "detservo data merge " + " ".join(str(r) for r in roots),
            "sources": [
                {
                    "path": str(r),
                    "name": ds.spec.name,
                    "folder": folder,
                    "images": {k: len(v) for k, v in ds.splits.items()},
                    "provenance": ds.spec.provenance,
                }
                for r, ds, folder in zip(roots, datasets, folders, strict=True)
            ],
        },
    )
    counts: dict[str, int] = {}
    with DatasetWriter(out, spec, overwrite=overwrite) as writer:
        for ds, folder, mapping in zip(datasets, folders, maps, strict=True):
            for split_name, split in ds.splits.items():
                n = copy_split(writer, split, prefix=f"{folder}/", class_map=mapping)
                counts[split_name] = counts.get(split_name, 0) + n
    return counts
