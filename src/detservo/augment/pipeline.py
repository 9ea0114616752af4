"""Build an albumentations pipeline from a recipe, seed it, run it on one sample.

The pipeline is an ``albumentations.Compose`` over pixel ``xyxy`` boxes (its
``pascal_voc`` format) with the class ids carried as ``labels``::

    t = build_pipeline("training/augment-paper.yaml", mean_rgb=dataset_mean_rgb(ds["train"]))
    out = t(image=rgb, bboxes=boxes_xyxy, labels=ids)

Boxes pushed partly out of the image by the geometry are clipped to it and kept
under the recipe's :class:`~detservo.augment.recipe.BoxRules`.

Seeding: :func:`reseed` gives every transform its own stream, derived from one
integer by ``numpy.random.SeedSequence(seed).spawn`` (albumentations' own
``Compose(seed=...)`` would give all transforms the same stream, correlating their
draws).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import albumentations as A
import numpy as np

from detservo.augment.cutmix import CutMix
from detservo.augment.hide_and_seek import HideAndSeek
from detservo.augment.recipe import Fill, Recipe, load_recipe
from detservo.augment.rotate import QuarterTurn
from detservo.datasets.boxes import as_boxes
from detservo.errors import ConfigError, DetservoError


def _resolve_fill(
    fill: Fill, mean_rgb: Sequence[float] | None, key: str, where: str
) -> tuple[float, ...]:
    if fill == "dataset_mean":
        if mean_rgb is None:
            raise ConfigError(
                f"key '{key}': 'dataset_mean' needs the dataset's mean colour "
                "(pass mean_rgb=detservo.augment.dataset_mean_rgb(split), or give an RGB triple)",
                where=where,
            )
        return tuple(float(v) for v in mean_rgb)
    return tuple(float(v) for v in fill)


def build_transforms(
    recipe: Recipe, mean_rgb: Sequence[float] | None = None, where: str = "<recipe>"
) -> list:
    """The recipe's transforms in pipeline order (see :mod:`detservo.augment.recipe`)."""
    steps: list = []
    if recipe.rotate90 is not None:
        r = recipe.rotate90
        steps.append(QuarterTurn(quarter_turns=r.quarter_turns, p=r.p))
    if recipe.hflip is not None:
        steps.append(A.HorizontalFlip(p=recipe.hflip.p))
    if recipe.crop_and_pad is not None:
        c = recipe.crop_and_pad
        lo, hi = c.percent
        steps.append(
            A.CropAndPad(
                percent=(lo, hi),
                keep_size=True,
                sample_independently=c.sample_independently,
                fill=_resolve_fill(c.fill, mean_rgb, "crop_and_pad.fill", where),
                p=c.p,
            )
        )
    if recipe.hide_and_seek is not None:
        h = recipe.hide_and_seek
        steps.append(
            HideAndSeek(
                cell_sizes=h.cell_sizes,
                reference_size=h.reference_size,
                hide_prob=h.hide_prob,
                fill=_resolve_fill(h.fill, mean_rgb, "hide_and_seek.fill", where),
                min_visibility=h.min_visibility,
                p=h.p,
            )
        )
    if recipe.cutmix is not None:
        m = recipe.cutmix
        steps.append(
            CutMix(
                folder=m.folder,
                area_range=m.area_range,
                beta=m.beta,
                min_visibility=m.min_visibility,
                avoid_boxes=m.avoid_boxes,
                cache_size=m.cache_size,
                p=m.p,
            )
        )
    photo = recipe.photometric
    if photo.brightness_contrast is not None:
        b = photo.brightness_contrast
        steps.append(
            A.RandomBrightnessContrast(
                brightness_limit=b.brightness_limit, contrast_limit=b.contrast_limit, p=b.p
            )
        )
    if photo.hue_saturation is not None:
        s = photo.hue_saturation
        steps.append(
            A.HueSaturationValue(
                hue_shift_limit=s.hue_shift_limit,
                sat_shift_limit=s.sat_shift_limit,
                val_shift_limit=s.val_shift_limit,
                p=s.p,
            )
        )
    if photo.blur is not None:
        steps.append(
            A.GaussianBlur(sigma_limit=photo.blur.sigma_range, blur_limit=0, p=photo.blur.p)
        )
    if photo.noise is not None:
        steps.append(A.GaussNoise(std_range=photo.noise.std_range, p=photo.noise.p))
    return steps


def build_pipeline(
    recipe: str | Path | dict[str, Any] | Recipe,
    *,
    seed: int | None = 0,
    mean_rgb: Sequence[float] | None = None,
) -> A.Compose:
    """An ``albumentations.Compose`` for ``recipe`` (a YAML path, a dict or a Recipe).

    ``mean_rgb`` (R, G, B in 0-255) resolves fills given as ``dataset_mean``;
    ``seed`` seeds every transform (None: fresh OS entropy). Bad recipes raise
    :class:`detservo.errors.ConfigError` naming the file and key.
    """
    where = str(recipe) if isinstance(recipe, (str, Path)) else "<dict>"
    rec = load_recipe(recipe)
    try:
        transforms = build_transforms(rec, mean_rgb=mean_rgb, where=where)
    except ValueError as exc:
        raise ConfigError(str(exc).splitlines()[0], where=where) from None
    rules = rec.boxes
    pipeline = A.Compose(
        transforms,
        bbox_params=A.BboxParams(
            format="pascal_voc",
            label_fields=["labels"],
            min_visibility=rules.min_visibility,
            min_area=rules.min_area,
            min_width=rules.min_size,
            min_height=rules.min_size,
            clip=True,
            filter_invalid_bboxes=True,
        ),
    )
    pipeline.recipe = rec  # type: ignore[attr-defined]
    reseed(pipeline, seed)
    return pipeline


def build_pipeline_for_split(
    recipe: str | Path | dict[str, Any] | Recipe, split, *, seed: int | None = 0
) -> A.Compose:
    """:func:`build_pipeline` for images of ``split`` (a :class:`detservo.datasets.Split`):
    ``dataset_mean`` fills take the split's mean colour (:func:`dataset_mean_rgb`),
    computed only when the recipe uses it."""
    needs_mean = load_recipe(recipe).needs_dataset_mean
    mean_rgb = dataset_mean_rgb(split) if needs_mean else None
    return build_pipeline(recipe, seed=seed, mean_rgb=mean_rgb)


def reseed(pipeline: A.Compose, seed: int | Sequence[int] | None) -> None:
    """Give the Compose and each of its transforms an independent stream from ``seed``
    (an int, a sequence of ints mixed by SeedSequence, or None for OS entropy)."""
    seq = np.random.SeedSequence(seed)
    children = seq.spawn(len(pipeline.transforms) + 1)
    pipeline.set_random_seed(int(children[0].generate_state(1)[0]))
    for transform, child in zip(pipeline.transforms, children[1:], strict=True):
        transform.set_random_seed(int(child.generate_state(1)[0]))


def set_rotation_cycle(pipeline: A.Compose, index: int | None) -> bool:
    """Force every :class:`QuarterTurn` in ``pipeline`` to its ``index``-th turn (cycling);
    None restores random draws. Returns whether the pipeline has a rotation step."""
    found = False
    for transform in pipeline.transforms:
        if isinstance(transform, QuarterTurn):
            transform.cycle_index = index
            found = True
    return found


def augment_sample(
    pipeline: A.Compose, image: np.ndarray, boxes, labels
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run ``pipeline`` on one image: returns (image uint8 HxWx3, boxes (M, 4) float64 xyxy
    pixels, labels (M,) int64); boxes dropped by a step leave with their labels."""
    boxes = as_boxes(boxes)
    labels = np.asarray(labels, dtype=np.int64).reshape(-1)
    if len(boxes) != len(labels):
        raise DetservoError(f"{len(boxes)} boxes but {len(labels)} labels")
    out = pipeline(image=image, bboxes=boxes, labels=labels)
    out_boxes = as_boxes(out["bboxes"])
    out_labels = np.asarray(out["labels"], dtype=np.int64).reshape(-1)
    return out["image"], out_boxes, out_labels


def dataset_mean_rgb(split, max_images: int = 200, seed: int = 0) -> tuple[float, float, float]:
    """Mean colour (R, G, B in 0-255) over the pixels of up to ``max_images`` images of
    a :class:`detservo.datasets.Split`, chosen by ``seed`` (every pixel weighs the same)."""
    n = len(split)
    if n == 0:
        raise DetservoError(
            f"split '{split.name}' has no images to take a mean colour from", where=split.root
        )
    rng = np.random.default_rng(seed)
    chosen = np.sort(rng.choice(n, size=min(n, max_images), replace=False))
    total = np.zeros(3)
    count = 0
    for i in chosen:
        image = split.read_image(int(i))
        total += image.reshape(-1, 3).sum(axis=0, dtype=np.float64)
        count += image.shape[0] * image.shape[1]
    mean = total / count
    return (float(mean[0]), float(mean[1]), float(mean[2]))
