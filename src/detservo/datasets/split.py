"""``detservo data split``: seeded, stratified train/val/test split.

Images are multi-label (an image holds several classes), so the split follows
iterative stratification (Sechidis, Tsoumakas and Vlahavas, 2011): each split s
wants ``f_s * n_c`` images of class c; images are taken rarest class first and
each goes to the split that still wants most of that class (ties: the split that
wants most images overall, then the seeded order). A final pass makes sure every
split with a non-zero fraction holds every class, moving single images from the
split richest in that class; a class with fewer images than splits is an error.

Split by folder (``by_folder``): the images of one folder (the folder part of their
``file_name``, e.g. one robot on one day) stay together, so that no folder is in two
splits. Whole folders are dealt out, largest first (ties in the seeded order), each to
the split furthest below its share of the images; a split left without a folder then
takes the smallest folder of the split holding most of them. With few folders the
fractions are met only roughly; the split files record their folders.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from pathlib import Path, PurePosixPath

import numpy as np

from detservo.datasets.canonical import Dataset, load
from detservo.errors import DetservoError


def assign_splits(
    image_classes: list[set[int]], fractions: dict[str, float], n_classes: int, seed: int = 0
) -> list[str]:
    """The split name of each image (see module doc). ``fractions`` sum to 1."""
    names = [s for s, f in fractions.items() if f > 0]
    frac = np.array([fractions[s] for s in names])
    n = len(image_classes)
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    counts = np.zeros(n_classes, dtype=np.int64)
    for classes in image_classes:
        for c in classes:
            counts[c] += 1
    for c in range(n_classes):
        if 0 < counts[c] < len(names):
            raise DetservoError(
                f"class {c} is in only {counts[c]} image(s): too few to appear in all {len(names)} splits"
            )
    want_class = frac[:, None] * counts[None, :].astype(float)  # (splits, classes)
    want_total = frac * n
    tie = rng.random(len(names)) * 1e-9
    assignment = np.empty(n, dtype=np.int64)

    def rarity(i: int) -> int:
        return min((counts[c] for c in image_classes[i]), default=n + 1)

    for i in sorted(order, key=rarity):  # sorted is stable: seeded order within a rarity
        classes = image_classes[i]
        if classes:
            rarest = min(classes, key=lambda c: (counts[c], c))
            score = want_class[:, rarest] + 1e-6 * want_total + tie
        else:
            score = want_total + tie
        s = int(np.argmax(score))
        assignment[i] = s
        want_total[s] -= 1
        for c in classes:
            want_class[s, c] -= 1
    _ensure_every_class(assignment, image_classes, len(names), n_classes)
    return [names[s] for s in assignment]


def _ensure_every_class(
    assignment: np.ndarray, image_classes: list[set[int]], n_splits: int, n_classes: int
) -> None:
    for c in range(n_classes):
        holders = [i for i, cl in enumerate(image_classes) if c in cl]
        if not holders:
            continue
        for s in range(n_splits):
            if any(assignment[i] == s for i in holders):
                continue
            per_split = np.bincount(assignment[holders], minlength=n_splits)
            donor = int(np.argmax(per_split))
            # move the donor's image with the fewest other classes
            candidates = [i for i in holders if assignment[i] == donor]
            i = min(candidates, key=lambda k: len(image_classes[k]))
            assignment[i] = s


def assign_groups(sizes: list[int], fractions: dict[str, float], seed: int = 0) -> list[str]:
    """The split name of each group of ``sizes[g]`` images (see module doc, by folder)."""
    names = [s for s, f in fractions.items() if f > 0]
    if len(sizes) < len(names):
        raise DetservoError(
            f"{len(sizes)} folder(s) are too few to split by folder into {', '.join(names)}"
        )
    want = np.array([fractions[s] for s in names]) * sum(sizes)
    order = np.random.default_rng(seed).permutation(len(sizes))
    assignment = np.empty(len(sizes), dtype=np.int64)
    for g in sorted(order, key=lambda g: -sizes[g]):  # stable: seeded order within a size
        k = int(np.argmax(want))
        assignment[g] = k
        want[k] -= sizes[g]
    for k in range(len(names)):
        if not np.any(assignment == k):
            donor = int(np.argmax(np.bincount(assignment, minlength=len(names))))
            mine = [g for g in range(len(sizes)) if assignment[g] == donor]
            assignment[min(mine, key=lambda g: sizes[g])] = k
    return [names[k] for k in assignment]


def folder_of(record: dict) -> str:
    """The folder part of an image record's ``file_name`` (``.`` at the top)."""
    return PurePosixPath(record["file_name"]).parent.as_posix()


def split_dataset(
    root: str | Path,
    val: float = 0.1,
    test: float = 0.1,
    seed: int = 0,
    by_folder: bool = False,
) -> Dataset:
    """Re-split the dataset at ``root`` (all its images pooled) into train/val/test in place:
    stratified by class, or with ``by_folder`` whole folders to a split."""
    if not (0 <= val < 1 and 0 <= test < 1 and val + test < 1):
        raise DetservoError(
            f"fractions val={val} test={test} must be in [0, 1) with val + test < 1"
        )
    ds = load(root)
    images, anns_by_image = [], defaultdict(list)
    for split in ds.splits.values():
        images.extend(split.images)
        for a in split.annotations:
            anns_by_image[a["image_id"]].append(a)
    images.sort(key=lambda r: r["id"])
    classes = [
        {a["category_id"] for a in anns_by_image[r["id"]] if not a.get("iscrowd", 0)}
        for r in images
    ]
    fractions = {"train": 1 - val - test, "val": val, "test": test}
    if len(images) < sum(1 for f in fractions.values() if f > 0):
        raise DetservoError(f"{len(images)} images are too few to split", where=ds.root)
    if by_folder:
        image_folders = [folder_of(r) for r in images]
        sizes = Counter(image_folders)
        folders = sorted(sizes)
        groups = assign_groups([sizes[f] for f in folders], fractions, seed)
        split_of = dict(zip(folders, groups, strict=True))
        names = [split_of[f] for f in image_folders]
    else:
        names = assign_splits(classes, fractions, len(ds.class_names), seed)
    cats = next(iter(ds.splits.values())).categories
    out = {}
    for s in (k for k, f in fractions.items() if f > 0):
        recs = [r for r, n in zip(images, names, strict=True) if n == s]
        info = {"dataset": ds.spec.name, "split": s, "seed": seed}
        if by_folder:
            info["folders"] = sorted({folder_of(r) for r in recs})
        out[s] = {
            "info": info,
            "images": recs,
            "annotations": [a for r in recs for a in anns_by_image[r["id"]]],
            "categories": cats,
        }
    ds.write_splits(out)
    return ds
