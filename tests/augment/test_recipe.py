"""Recipes: the shipped ones build; strict keys and values; seeding."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from detservo.augment import (
    CutMix,
    HideAndSeek,
    QuarterTurn,
    augment_sample,
    build_pipeline,
    load_recipe,
)
from detservo.errors import ConfigError

from .scenes import rectangles_scene

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "training").glob("augment-*.yaml"))
RECIPES = SHIPPED + sorted((ROOT / "studies" / "configs").rglob("augment-*.yaml"))
MEAN = (110.0, 100.0, 90.0)


def test_the_shipped_recipes_are_there():
    assert {p.name for p in SHIPPED} >= {"augment-paper.yaml", "augment-synth.yaml"}


@pytest.mark.parametrize("path", RECIPES, ids=lambda p: p.name)
def test_shipped_recipes_build_and_run(path):
    pipeline = build_pipeline(path, mean_rgb=MEAN, seed=0)
    image, boxes, labels = rectangles_scene(480, 640, 4, np.random.default_rng(0))
    for _ in range(5):
        out, out_boxes, out_labels = augment_sample(pipeline, image, boxes, labels)
        assert out.dtype == np.uint8 and out.shape[2] == 3
        assert len(out_boxes) == len(out_labels)


def test_paper_recipe_has_the_four_augmentations():
    kinds = [
        type(t)
        for t in build_pipeline(ROOT / "training/augment-paper.yaml", mean_rgb=MEAN).transforms
    ]
    assert kinds[0] is QuarterTurn and HideAndSeek in kinds and CutMix in kinds
    assert "CropAndPad" in [k.__name__ for k in kinds]
    hs = next(
        t
        for t in build_pipeline(ROOT / "training/augment-paper.yaml", mean_rgb=MEAN).transforms
        if isinstance(t, HideAndSeek)
    )
    assert hs.fill == MEAN  # dataset_mean resolved to the given mean


def test_unknown_key_names_key_and_file(tmp_path):
    path = tmp_path / "r.yaml"
    path.write_text("hide_and_seek:\n  cell_size: [16]\n")
    with pytest.raises(ConfigError, match=r"r\.yaml.*hide_and_seek\.cell_size"):
        build_pipeline(path)


@pytest.mark.parametrize(
    "recipe, pattern",
    [
        ({"rotate90": {"p": 2.0}}, "p must be"),
        ({"rotate90": {"quarter_turns": [5]}}, "quarter_turns"),
        ({"crop_and_pad": {"percent": [0.3, 0.1]}}, "percent"),
        ({"cutmix": {"area_range": [0.0, 0.5]}}, "area_range"),
        ({"hide_and_seek": {"fill": [1, 2, 3], "hide_prob": 3}}, "hide_prob"),
        ({"hide_and_seek": {"fill": "mean"}}, "fill"),
        ({"photometric": {"blur": {"sigma_range": [0, 1]}}}, "sigma_range"),
    ],
)
def test_bad_values_are_config_errors(recipe, pattern):
    with pytest.raises(ConfigError, match=pattern):
        build_pipeline(recipe)


def test_dataset_mean_needs_a_mean():
    with pytest.raises(ConfigError, match="dataset_mean"):
        build_pipeline({"hide_and_seek": {"fill": "dataset_mean"}})
    assert load_recipe({"hide_and_seek": {}}).needs_dataset_mean


def _run(pipeline, n=8):
    rng = np.random.default_rng(1)
    outs = []
    for _ in range(n):
        image, boxes, labels = rectangles_scene(240, 320, 3, rng, min_size=30, max_size=70)
        outs.append(augment_sample(pipeline, image, boxes, labels))
    return outs


def test_same_seed_same_output_other_seed_other_output():
    recipe = ROOT / "training/augment-synth.yaml"
    a = _run(build_pipeline(recipe, seed=5, mean_rgb=MEAN))
    b = _run(build_pipeline(recipe, seed=5, mean_rgb=MEAN))
    c = _run(build_pipeline(recipe, seed=6, mean_rgb=MEAN))
    for (ia, ba, la), (ib, bb, lb) in zip(a, b, strict=True):
        np.testing.assert_array_equal(ia, ib)
        np.testing.assert_array_equal(ba, bb)
        np.testing.assert_array_equal(la, lb)
    assert any(
        ia.shape != ic.shape or not np.array_equal(ia, ic)
        for (ia, _, _), (ic, _, _) in zip(a, c, strict=True)
    )


def test_transforms_get_independent_streams():
    pipeline = build_pipeline({"rotate90": {}, "hide_and_seek": {"fill": [0, 0, 0]}}, seed=0)
    draws = [t.py_random.random() for t in pipeline.transforms]
    assert draws[0] != draws[1]


def test_perf_rows_are_registered_and_run():
    from detservo import perf

    rows = perf.run(["augment"], quick=True)
    assert [r.name for r in rows] == ["augment paper recipe", "augment synth recipe"]
    assert all(r.value > 0 and r.unit == "images/s" and r.threads == 1 for r in rows)
