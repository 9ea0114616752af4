"""Augmentation recipes: the strict YAML schema of ``training/augment-*.yaml``.

A recipe lists optional steps; :func:`detservo.augment.build_pipeline` applies the
present ones in a fixed order (geometry first, then occlusion, then colour)::

    rotate90 -> hflip -> crop_and_pad -> hide_and_seek -> cutmix -> photometric

Every step has a probability ``p`` of being applied to an image. Colours are RGB
in 0-255; sizes are pixels unless named as fractions. A ``fill`` is either an RGB
triple or the string ``dataset_mean`` (the mean colour of the training images,
supplied by the caller, see :func:`detservo.augment.dataset_mean_rgb`).

Rotations are given in quarter turns (k in {0, 1, 2, 3} is a rotation by
k * pi / 2 counter-clockwise), so no angle unit appears in the file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from detservo.config import load_config

Fill = tuple[float, float, float] | Literal["dataset_mean"]


def _check_p(p: float) -> None:
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"p must be in [0, 1], got {p}")


def _normalise_fill(step: Any) -> None:
    """Check ``step.fill`` (an RGB triple or 'dataset_mean') and store it as a tuple."""
    fill = step.fill
    if fill == "dataset_mean":
        return
    ok = (
        isinstance(fill, (list, tuple))
        and len(fill) == 3
        and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v <= 255 for v in fill
        )
    )
    if not ok:
        raise ValueError(
            f"fill must be an RGB triple [r, g, b] in 0-255 or 'dataset_mean', got {fill!r}"
        )
    object.__setattr__(step, "fill", tuple(float(v) for v in fill))


def _check_fraction(name: str, value: float | None, allow_zero: bool = False) -> None:
    if value is None:
        return
    low_ok = value >= 0.0 if allow_zero else value > 0.0
    if not (low_ok and value <= 1.0):
        raise ValueError(f"{name} must be in {'[0' if allow_zero else '(0'}, 1], got {value}")


@dataclass(frozen=True)
class Rotate90Step:
    """Rotation by k quarter turns, k drawn uniformly from ``quarter_turns``.

    Offline expansion (``detservo data augment --copies K``) cycles through the
    list instead: copy c uses ``quarter_turns[c % len(quarter_turns)]``.
    """

    quarter_turns: tuple[int, ...] = (0, 1, 2, 3)
    p: float = 1.0

    def __post_init__(self):
        _check_p(self.p)
        if not self.quarter_turns or any(k not in (0, 1, 2, 3) for k in self.quarter_turns):
            raise ValueError(
                f"quarter_turns must be a non-empty list of 0..3, got {list(self.quarter_turns)}"
            )


@dataclass(frozen=True)
class HorizontalFlipStep:
    """Mirror about the vertical centre line: a box (x0, y0, x1, y1) in an image of
    width W becomes (W - x1, y0, W - x0, y1). For scenes without a left or right
    (a soccer field, a robot's view of a table); not for text or handed objects."""

    p: float = 0.5

    def __post_init__(self):
        _check_p(self.p)


@dataclass(frozen=True)
class CropAndPadStep:
    """Each side moves by a fraction of the image size drawn from ``percent``
    (negative crops, positive pads); the result is resized back to the input size."""

    percent: tuple[float, float] = (-0.15, 0.25)
    sample_independently: bool = True
    fill: Any = (0.0, 0.0, 0.0)  # Fill: [r, g, b] or 'dataset_mean'
    p: float = 1.0

    def __post_init__(self):
        _check_p(self.p)
        _normalise_fill(self)
        lo, hi = self.percent
        if not -0.5 < lo <= hi:
            raise ValueError(f"percent must satisfy -0.5 < low <= high, got {list(self.percent)}")


@dataclass(frozen=True)
class HideAndSeekStep:
    """Grid hiding (see :class:`detservo.augment.HideAndSeek`)."""

    cell_sizes: tuple[int, ...] = (0, 16, 32, 44, 56)
    reference_size: int = 224
    hide_prob: float = 0.5
    fill: Any = "dataset_mean"  # Fill: [r, g, b] or 'dataset_mean'
    min_visibility: float | None = None
    p: float = 1.0

    def __post_init__(self):
        _check_p(self.p)
        _normalise_fill(self)
        if not self.cell_sizes or any(s < 0 for s in self.cell_sizes):
            raise ValueError(
                f"cell_sizes must be a non-empty list of sizes >= 0, got {list(self.cell_sizes)}"
            )
        if self.reference_size <= 0:
            raise ValueError(f"reference_size must be > 0, got {self.reference_size}")
        _check_fraction("hide_prob", self.hide_prob, allow_zero=True)
        _check_fraction("min_visibility", self.min_visibility)


@dataclass(frozen=True)
class CutMixStep:
    """Rectangle pasting (see :class:`detservo.augment.CutMix`). ``folder``: a folder
    of unlabelled images (relative paths are taken from the working directory);
    None uses generated textures."""

    folder: Path | None = None
    area_range: tuple[float, float] = (0.05, 0.4)
    beta: tuple[float, float] = (1.0, 1.0)
    min_visibility: float = 0.3
    avoid_boxes: bool = False
    cache_size: int = 64
    p: float = 0.5

    def __post_init__(self):
        _check_p(self.p)
        lo, hi = self.area_range
        if not 0.0 < lo <= hi <= 1.0:
            raise ValueError(
                f"area_range must satisfy 0 < low <= high <= 1, got {list(self.area_range)}"
            )
        if not (self.beta[0] > 0 and self.beta[1] > 0):
            raise ValueError(f"beta parameters must be > 0, got {list(self.beta)}")
        _check_fraction("min_visibility", self.min_visibility)
        if self.cache_size < 1:
            raise ValueError(f"cache_size must be >= 1, got {self.cache_size}")


@dataclass(frozen=True)
class BrightnessContrastStep:
    """Brightness shift and contrast gain, each drawn from +- its limit (fractions)."""

    brightness_limit: float = 0.2
    contrast_limit: float = 0.2
    p: float = 0.5

    def __post_init__(self):
        _check_p(self.p)


@dataclass(frozen=True)
class HueSaturationStep:
    """Hue, saturation and value shifts drawn from +- their limits (OpenCV HSV units:
    hue in 0-180, saturation and value in 0-255)."""

    hue_shift_limit: int = 10
    sat_shift_limit: int = 20
    val_shift_limit: int = 10
    p: float = 0.5

    def __post_init__(self):
        _check_p(self.p)


@dataclass(frozen=True)
class BlurStep:
    """Gaussian blur, standard deviation drawn from ``sigma_range`` (pixels)."""

    sigma_range: tuple[float, float] = (0.5, 1.5)
    p: float = 0.2

    def __post_init__(self):
        _check_p(self.p)
        if not 0 < self.sigma_range[0] <= self.sigma_range[1]:
            raise ValueError(
                f"sigma_range must satisfy 0 < low <= high, got {list(self.sigma_range)}"
            )


@dataclass(frozen=True)
class NoiseStep:
    """Additive Gaussian noise, standard deviation drawn from ``std_range`` (fraction
    of the 0-255 range)."""

    std_range: tuple[float, float] = (0.01, 0.04)
    p: float = 0.2

    def __post_init__(self):
        _check_p(self.p)
        if not 0 <= self.std_range[0] <= self.std_range[1] <= 1:
            raise ValueError(
                f"std_range must satisfy 0 <= low <= high <= 1, got {list(self.std_range)}"
            )


@dataclass(frozen=True)
class PhotometricSteps:
    brightness_contrast: BrightnessContrastStep | None = None
    hue_saturation: HueSaturationStep | None = None
    blur: BlurStep | None = None
    noise: NoiseStep | None = None


@dataclass(frozen=True)
class BoxRules:
    """Rules for boxes that geometry pushes partly out of the image (crop): a box is
    clipped to the image and kept only if at least ``min_visibility`` of its area is
    still inside, its area is at least ``min_area`` px^2 and both sides at least
    ``min_size`` px."""

    min_visibility: float = 0.3
    min_area: float = 16.0
    min_size: float = 2.0

    def __post_init__(self):
        if not 0.0 <= self.min_visibility <= 1.0:
            raise ValueError(f"min_visibility must be in [0, 1], got {self.min_visibility}")
        if self.min_area < 0 or self.min_size < 0:
            raise ValueError("min_area and min_size must be >= 0")


@dataclass(frozen=True)
class Recipe:
    """An augmentation recipe (module doc). Absent steps are not applied."""

    name: str = "augment"
    description: str = ""
    rotate90: Rotate90Step | None = None
    hflip: HorizontalFlipStep | None = None
    crop_and_pad: CropAndPadStep | None = None
    hide_and_seek: HideAndSeekStep | None = None
    cutmix: CutMixStep | None = None
    photometric: PhotometricSteps = field(default_factory=PhotometricSteps)
    boxes: BoxRules = field(default_factory=BoxRules)

    def fills(self) -> list[Fill]:
        """The fill colours the recipe uses (to know whether it needs the dataset mean)."""
        out: list[Fill] = []
        if self.crop_and_pad is not None:
            out.append(self.crop_and_pad.fill)
        if self.hide_and_seek is not None:
            out.append(self.hide_and_seek.fill)
        return out

    @property
    def needs_dataset_mean(self) -> bool:
        return "dataset_mean" in self.fills()


def load_recipe(source: str | Path | dict[str, Any] | Recipe) -> Recipe:
    """A :class:`Recipe` from a YAML path, a parsed dict or a Recipe (returned as is).

    Unknown keys and bad values raise :class:`detservo.errors.ConfigError` naming the
    key and the file.
    """
    if isinstance(source, Recipe):
        return source
    return load_config(Recipe, source)
