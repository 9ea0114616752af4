"""The augmentation stage: albumentations pipelines built from strict YAML recipes.

- :func:`build_pipeline` (recipe -> ``albumentations.Compose`` over pixel xyxy boxes
  with ``labels``), :func:`build_pipeline_for_split` (the same, ``dataset_mean`` fills
  resolved from a split), :func:`augment_sample`, :func:`reseed`, :func:`dataset_mean_rgb`;
- our transforms :class:`HideAndSeek`, :class:`CutMix` and :class:`QuarterTurn`,
  usable in any Compose;
- :class:`AugmentedSplit` (online, a torch Dataset over a split) and
  :func:`augment_dataset` (offline, ``detservo data augment``).
"""

from detservo.augment.cutmix import CutMix
from detservo.augment.hide_and_seek import HideAndSeek
from detservo.augment.pipeline import (
    augment_sample,
    build_pipeline,
    build_pipeline_for_split,
    dataset_mean_rgb,
    reseed,
    set_rotation_cycle,
)
from detservo.augment.recipe import Recipe, load_recipe
from detservo.augment.rotate import QuarterTurn

__all__ = [
    "AugmentedSplit",
    "CutMix",
    "HideAndSeek",
    "QuarterTurn",
    "Recipe",
    "augment_dataset",
    "augment_sample",
    "build_pipeline",
    "build_pipeline_for_split",
    "dataset_mean_rgb",
    "load_recipe",
    "reseed",
    "set_rotation_cycle",
    "worker_init_fn",
]


def __getattr__(name: str):
    # The online wrapper needs torch; the offline writer the dataset writer. Load on use.
    if name in ("AugmentedSplit", "worker_init_fn"):
        from detservo.augment import online

        return getattr(online, name)
    if name == "augment_dataset":
        from detservo.augment.offline import augment_dataset

        return augment_dataset
    raise AttributeError(f"module 'detservo.augment' has no attribute {name!r}")
