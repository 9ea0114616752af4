"""Offline augmentation: write K augmented copies of every training image.

``augment_dataset(src, recipe, copies=K, out=OUT)`` writes a new canonical dataset:
``train`` holds K copies of each training image, each through the recipe's
pipeline; every other split (val, test) is copied byte for byte with its records.
Copy c of an image has its rotation forced to the recipe's ``quarter_turns[c % n]``
(so ``--copies 4`` with the paper recipe gives each image at 0, 1, 2 and 3 quarter
turns, the paper's expansion); every other step draws as usual. Each copy is
seeded from ``SeedSequence([seed, image index, c])``, so the output does not depend
on the order of work and the same seed gives the same dataset.
"""

from __future__ import annotations

import os
from pathlib import Path, PurePosixPath
from typing import Any

from detservo.augment.pipeline import (
    augment_sample,
    build_pipeline,
    dataset_mean_rgb,
    reseed,
    set_rotation_cycle,
)
from detservo.augment.recipe import Recipe, load_recipe
from detservo.config import to_dict
from detservo.datasets.canonical import DatasetWriter, copy_split, load
from detservo.datasets.imageio import image_files, write_image
from detservo.errors import DetservoError
from detservo.outputs import check_not_in_place, dataset_folders, real_folders
from detservo.progress import track


def _copy_name(file_name: str, copy: int) -> str:
    """``dir/stem_aug<copy>.ext``; formats we cannot encode (.bmp, .webp) become .png."""
    path = PurePosixPath(file_name)
    suffix = path.suffix if path.suffix.lower() in (".jpg", ".jpeg", ".png") else ".png"
    return str(path.with_name(f"{path.stem}_aug{copy}{suffix}"))


def recipe_inputs(recipe: Recipe) -> list[Path]:
    """The files a recipe refers to: its CutMix folder and where that folder's images
    really live (:func:`detservo.outputs.real_folders`)."""
    folder = recipe.cutmix.folder if recipe.cutmix is not None else None
    if folder is None or not Path(folder).is_dir():
        return []
    return [Path(folder), *real_folders(image_files(Path(folder)))]


def augment_dataset(
    src: str | os.PathLike,
    recipe: str | Path | dict[str, Any] | Recipe,
    out: str | os.PathLike,
    copies: int = 4,
    seed: int = 0,
    overwrite: bool = False,
) -> dict[str, int]:
    """Write ``out``: ``copies`` augmented copies of each image of ``src``'s train split,
    the other splits copied untouched (module doc). Returns images written per split."""
    if copies < 1:
        raise DetservoError(f"--copies must be >= 1, got {copies}")
    check_not_in_place(out, [src, recipe if isinstance(recipe, (str, os.PathLike)) else None])
    dataset = load(src)
    if "train" not in dataset:
        raise DetservoError(
            "no train split to augment (run 'detservo data split' first)", where=dataset.root
        )
    rec = load_recipe(recipe)
    check_not_in_place(out, [*dataset_folders(dataset), *recipe_inputs(rec)])
    train = dataset["train"]
    mean_rgb = dataset_mean_rgb(train) if rec.needs_dataset_mean else None
    pipeline = build_pipeline(
        recipe if isinstance(recipe, (str, Path)) else rec, seed=seed, mean_rgb=mean_rgb
    )
    spec = dataset.spec.with_provenance(
        augment={
            "source": str(src),
            "recipe": str(recipe) if isinstance(recipe, (str, Path)) else rec.name,
            "recipe_config": to_dict(rec),
            "copies": copies,
            "seed": seed,
            "dataset_mean_rgb": list(mean_rgb) if mean_rgb is not None else None,
        }
    )
    counts: dict[str, int] = {}
    with DatasetWriter(out, spec, overwrite=overwrite) as writer:
        work = [(i, c) for i in range(len(train)) for c in range(copies)]
        index = -1
        for i, c in track(work, "augment train"):
            if i != index:
                sample = train.sample(i)
                index = i
            reseed(pipeline, [seed, i, c])
            set_rotation_cycle(pipeline, c)
            image, boxes, labels = augment_sample(
                pipeline, sample.image, sample.boxes, sample.labels
            )
            name = writer.reserve_name(_copy_name(sample.record["file_name"], c))
            path = writer.images_dir / name
            path.parent.mkdir(parents=True, exist_ok=True)
            write_image(path, image)
            writer.add_image(
                "train",
                name,
                image.shape[1],
                image.shape[0],
                boxes,
                labels,
                record_extra={"augmented_from": sample.record["file_name"], "copy": c},
            )
        counts["train"] = len(work)
        for name, split in dataset.splits.items():
            if name != "train":
                copy_split(writer, split)
                counts[name] = len(split)
    return counts
