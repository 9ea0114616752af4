"""Online augmentation: a torch Dataset that augments a split's images as they are read.

Each item is a :class:`detservo.datasets.Sample` whose image, boxes and labels have
been through the recipe's pipeline (``annotations`` is empty: the COCO records do not
describe the augmented boxes). Use :func:`worker_init_fn` with a
``torch.utils.data.DataLoader`` so that each worker draws its own stream: worker w
reseeds its copy of the pipeline from ``SeedSequence([seed, torch_worker_seed])``,
where torch's worker seed is ``base_seed + w`` and ``base_seed`` comes from the
DataLoader's generator. Fix that generator (or ``torch.manual_seed``) and the
streams are reproducible; the workers' streams differ from one another.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch.utils.data

from detservo.augment.pipeline import augment_sample, build_pipeline, dataset_mean_rgb, reseed
from detservo.augment.recipe import Recipe, load_recipe
from detservo.datasets.canonical import Sample, Split


class AugmentedSplit(torch.utils.data.Dataset):
    """``split`` seen through ``recipe`` (a YAML path, dict or Recipe).

    ``mean_rgb`` resolves ``dataset_mean`` fills; by default it is computed from the
    split itself (:func:`detservo.augment.dataset_mean_rgb`) when the recipe needs it.
    In the main process (``num_workers=0``) the stream is the one seeded by ``seed``.
    """

    def __init__(
        self,
        split: Split,
        recipe: str | Path | dict[str, Any] | Recipe,
        seed: int = 0,
        mean_rgb: tuple[float, float, float] | None = None,
    ):
        self.split = split
        self.recipe = load_recipe(recipe)
        self.seed = int(seed)
        if mean_rgb is None and self.recipe.needs_dataset_mean:
            mean_rgb = dataset_mean_rgb(split)
        self.mean_rgb = mean_rgb
        where = recipe if isinstance(recipe, (str, Path)) else None
        self.pipeline = build_pipeline(where or self.recipe, seed=self.seed, mean_rgb=mean_rgb)

    def __len__(self) -> int:
        return len(self.split)

    def reseed(self, seed: int | list[int]) -> None:
        """Restart the pipeline's random streams from ``seed``."""
        reseed(self.pipeline, seed)

    def __getitem__(self, index: int) -> Sample:
        sample = self.split.sample(index)
        image, boxes, labels = augment_sample(
            self.pipeline, sample.image, sample.boxes, sample.labels
        )
        return Sample(image, boxes, labels, sample.record, [])


def _find_augmented(dataset: Any, depth: int = 0) -> AugmentedSplit | None:
    """The AugmentedSplit inside ``dataset``: itself, or reached through the usual
    wrapper attributes (``Subset.dataset``, a ``source`` or ``dataset`` attribute)."""
    if isinstance(dataset, AugmentedSplit):
        return dataset
    if depth >= 4:
        return None
    for attr in ("dataset", "source"):
        inner = getattr(dataset, attr, None)
        if inner is not None and inner is not dataset:
            found = _find_augmented(inner, depth + 1)
            if found is not None:
                return found
    return None


def worker_init_fn(worker_id: int) -> None:
    """DataLoader hook: reseed this worker's :class:`AugmentedSplit` (found in the
    loader's dataset or a wrapper around it) from
    ``SeedSequence([dataset.seed, torch worker seed])`` (module doc)."""
    info = torch.utils.data.get_worker_info()
    if info is None:  # called outside a worker
        return
    dataset = _find_augmented(info.dataset)
    if dataset is not None:
        dataset.reseed([dataset.seed, info.seed % 2**63])
