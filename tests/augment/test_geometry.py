"""Box correctness of the geometric steps: each output box against the extent of its
object's colour in the output image."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from detservo.augment import QuarterTurn, augment_sample, build_pipeline, set_rotation_cycle

from .scenes import classify, colour_extent, iou, rectangles_scene

ROOT = Path(__file__).resolve().parents[2]
H, W = 360, 480  # non-square on purpose: rotation must swap the sizes


def _check_boxes_match(image, boxes, labels, min_iou, extra_colours=()):
    classes = classify(image, extra_colours)
    h, w = image.shape[:2]
    for box, label in zip(boxes, labels, strict=True):
        assert 0 <= box[0] < box[2] <= w and 0 <= box[1] < box[3] <= h, (
            f"box {box} leaves the {w}x{h} image"
        )
        extent = colour_extent(classes, int(label))
        assert extent is not None, f"box {box} of label {label} has no pixels of its colour"
        assert iou(box, extent) >= min_iou, f"label {label}: box {box} vs colour extent {extent}"


@pytest.mark.parametrize("k", [0, 1, 2, 3])
def test_quarter_turn_is_box_exact_on_non_square_images(k):
    image, boxes, labels = rectangles_scene(H, W, 5, np.random.default_rng(k))
    pipeline = build_pipeline(
        {"rotate90": {"quarter_turns": [0, 1, 2, 3]}, "boxes": {"min_area": 0}}
    )
    set_rotation_cycle(pipeline, k)
    out, out_boxes, out_labels = augment_sample(pipeline, image, boxes, labels)
    assert out.shape[:2] == ((W, H) if k % 2 else (H, W))
    np.testing.assert_array_equal(out, np.rot90(image, k))  # counter-clockwise k quarter turns
    assert list(out_labels) == list(labels)
    classes = classify(out)
    for box, label in zip(out_boxes, out_labels, strict=True):
        # exact up to albumentations' internal float32 normalisation (~1e-5 px)
        np.testing.assert_allclose(box, colour_extent(classes, int(label)), rtol=0, atol=1e-3)


def test_quarter_turn_draws_uniformly_over_its_turns():
    t = QuarterTurn(quarter_turns=(0, 1, 2, 3), p=1.0)
    t.set_random_seed(11)
    counts = np.bincount([t.get_params()["factor"] for _ in range(4000)], minlength=4)
    expected = 1000.0
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert chi2 < 16.27, counts  # chi-square, 3 dof, p = 0.001


def test_quarter_turn_rejects_bad_turns():
    with pytest.raises(ValueError, match="quarter_turns"):
        QuarterTurn(quarter_turns=(0, 4))


def test_horizontal_flip_mirrors_pixels_and_boxes():
    image, boxes, labels = rectangles_scene(H, W, 5, np.random.default_rng(3))
    pipeline = build_pipeline({"hflip": {"p": 1.0}, "boxes": {"min_area": 0}})
    out, out_boxes, out_labels = augment_sample(pipeline, image, boxes, labels)
    np.testing.assert_array_equal(out, image[:, ::-1])
    expected = np.stack([W - boxes[:, 2], boxes[:, 1], W - boxes[:, 0], boxes[:, 3]], axis=1)
    np.testing.assert_allclose(out_boxes, expected, rtol=0, atol=1e-3)
    assert list(out_labels) == list(labels)
    with pytest.raises(Exception, match="p must be in"):
        build_pipeline({"hflip": {"p": 1.5}})


def test_crop_and_pad_boxes_follow_the_pixels():
    rng = np.random.default_rng(1)
    pipeline = build_pipeline(
        {
            "crop_and_pad": {"percent": [-0.15, 0.25], "fill": [0, 0, 0]},
            "boxes": {"min_visibility": 0.3, "min_area": 400, "min_size": 8},
        },
        seed=4,
    )
    seen = 0
    for _ in range(25):
        image, boxes, labels = rectangles_scene(H, W, 5, rng)
        out, out_boxes, out_labels = augment_sample(pipeline, image, boxes, labels)
        assert out.shape == image.shape  # output size kept
        _check_boxes_match(out, out_boxes, out_labels, 0.97, extra_colours=[(0, 0, 0)])
        seen += len(out_boxes)
    assert seen > 80  # most boxes survive: the test saw real crops and pads


def test_pad_only_keeps_every_box():
    rng = np.random.default_rng(2)
    pipeline = build_pipeline({"crop_and_pad": {"percent": [0.0, 0.25], "fill": [0, 0, 0]}}, seed=1)
    image, boxes, labels = rectangles_scene(H, W, 5, rng)
    out, out_boxes, out_labels = augment_sample(pipeline, image, boxes, labels)
    assert sorted(out_labels) == list(labels)
    _check_boxes_match(out, out_boxes, out_labels, 0.97, extra_colours=[(0, 0, 0)])


def test_whole_geometric_recipe_with_cutmix(tmp_path):
    """rotate90 -> crop_and_pad -> cutmix (from a folder of one-colour images): every
    surviving box is the extent of its visible colour."""
    from detservo.datasets.imageio import write_image

    folder = tmp_path / "unlabelled"
    patch_colours = [(40, 90, 20), (90, 20, 60)]
    for i, c in enumerate(patch_colours):
        write_image(folder / f"u{i}.png", np.full((100, 150, 3), c, np.uint8))
    pipeline = build_pipeline(
        {
            "rotate90": {},
            "crop_and_pad": {"percent": [-0.15, 0.25], "fill": [0, 0, 0]},
            "cutmix": {
                "folder": str(folder),
                "p": 1.0,
                "area_range": [0.05, 0.4],
                "min_visibility": 0.3,
            },
            "boxes": {"min_visibility": 0.3, "min_area": 400, "min_size": 8},
        },
        seed=9,
    )
    rng = np.random.default_rng(3)
    shapes = set()
    for _ in range(25):
        image, boxes, labels = rectangles_scene(H, W, 5, rng)
        out, out_boxes, out_labels = augment_sample(pipeline, image, boxes, labels)
        shapes.add(out.shape[:2])
        _check_boxes_match(
            out, out_boxes, out_labels, 0.97, extra_colours=[(0, 0, 0), *patch_colours]
        )
    assert shapes == {(H, W), (W, H)}


def test_the_paper_recipe_end_to_end(tmp_path):
    """The shipped paper recipe (hide-and-seek included, which keeps boxes): every box
    contains the visible extent of its colour, and matches it (IoU >= 0.97) whenever
    hide-and-seek drew cell size 0 for that image."""
    from detservo.augment import HideAndSeek
    from detservo.datasets.imageio import write_image

    hide = (15, 160, 110)
    patch_colours = [(40, 90, 20), (90, 20, 60)]
    folder = tmp_path / "unlabelled"
    for i, c in enumerate(patch_colours):
        write_image(folder / f"u{i}.png", np.full((100, 150, 3), c, np.uint8))
    from detservo.augment.recipe import load_recipe

    recipe = load_recipe(ROOT / "training/augment-paper.yaml")
    recipe = replace(recipe, cutmix=replace(recipe.cutmix, folder=folder))
    pipeline = build_pipeline(recipe, seed=2, mean_rgb=hide)
    has = next(t for t in pipeline.transforms if isinstance(t, HideAndSeek))
    rng = np.random.default_rng(6)
    unhidden = 0
    for _ in range(30):
        image, boxes, labels = rectangles_scene(H, W, 5, rng)
        out, out_boxes, out_labels = augment_sample(pipeline, image, boxes, labels)
        extra = [(0, 0, 0), hide, *patch_colours]
        if has.params.get("cell_size") == 0:
            _check_boxes_match(out, out_boxes, out_labels, 0.97, extra_colours=extra)
            unhidden += 1
            continue
        classes = classify(out, extra)
        for box, label in zip(out_boxes, out_labels, strict=True):
            extent = colour_extent(classes, int(label))
            if extent is not None:  # fully hidden objects keep their box (no pixels to compare)
                assert np.all(extent[:2] >= box[:2] - 1) and np.all(extent[2:] <= box[2:] + 1), (
                    box,
                    extent,
                )
    assert unhidden >= 3
