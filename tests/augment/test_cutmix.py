"""CutMix: covered boxes go, the visibility rule holds, pasted pixels come from the
folder, boxes stay inside the image, the folder cache is lazy and bounded."""

from __future__ import annotations

import albumentations as A
import numpy as np
import pytest

from detservo.augment import CutMix
from detservo.augment.cutmix import ImageFolder, visible_part
from detservo.datasets.imageio import write_image
from detservo.errors import DetservoError

from .scenes import classify, colour_extent, rectangles_scene

H, W = 240, 320
FOLDER_COLOURS = [(40, 90, 20), (90, 20, 60), (20, 60, 90)]


@pytest.fixture
def folder(tmp_path):
    root = tmp_path / "unlabelled"
    for i, c in enumerate(FOLDER_COLOURS):
        write_image(root / f"img{i}.png", np.full((90 + 10 * i, 130, 3), c, np.uint8))
    (root / "notes.txt").write_text("not an image")
    return root


def _compose(t):
    return A.Compose([t], bbox_params=A.BboxParams(format="pascal_voc", label_fields=["labels"]))


def _pasted_mask(out, image):
    return (out != image).any(-1)


def test_visible_part_hand_cases():
    boxes = np.array(
        [
            [10, 10, 20, 20],  # fully covered
            [0, 0, 40, 40],  # patch inside: bbox unchanged, 1/16 hidden
            [20, 8, 30, 30],  # patch spans its width at the top: top cut to y = 25
            [5, 12, 30, 18],  # patch spans its height on the right: right cut to x = 10
            [50, 50, 60, 60],  # untouched
        ],
        dtype=float,
    )
    frac, vis = visible_part(boxes, np.array([10, 5, 35, 25]))
    np.testing.assert_allclose(frac, [0.0, 1 - 500 / 1600, 1 - 170 / 220, 1 - 120 / 150, 1.0])
    np.testing.assert_allclose(
        vis[1:], [[0, 0, 40, 40], [20, 25, 30, 30], [5, 12, 10, 18], [50, 50, 60, 60]]
    )


@pytest.mark.parametrize("min_visibility", [0.3, 0.7])
def test_visibility_rule_against_the_pixels(folder, min_visibility):
    t = CutMix(folder=folder, area_range=(0.1, 0.6), min_visibility=min_visibility, p=1.0)
    pipeline = _compose(t)
    pipeline.set_random_seed(1)
    rng = np.random.default_rng(4)
    outcomes = set()
    for _ in range(30):
        image, boxes, labels = rectangles_scene(H, W, 4, rng, min_size=30, max_size=80, gap=6)
        out = pipeline(image=image, bboxes=boxes, labels=labels)
        classes = classify(out["image"], FOLDER_COLOURS)
        kept = dict(zip((int(v) for v in out["labels"]), out["bboxes"], strict=True))
        for k, box in enumerate(boxes.astype(int)):
            x0, y0, x1, y1 = box
            visible = (classes[y0:y1, x0:x1] == k).mean()
            if visible == 0:
                assert k not in kept, "a fully covered box survived"
                outcomes.add("covered")
            elif visible < min_visibility:
                assert k not in kept, (k, visible)
                outcomes.add("dropped")
            else:
                assert k in kept, (k, visible)
                np.testing.assert_allclose(
                    kept[k], colour_extent(classes, k), atol=1e-3
                )  # shrunk exactly
                outcomes.add("kept")
        for box in out["bboxes"]:
            assert 0 <= box[0] < box[2] <= W and 0 <= box[1] < box[3] <= H
    assert outcomes == {"covered", "dropped", "kept"}


def test_pasted_pixels_come_from_the_folder_images(folder):
    t = CutMix(folder=folder, area_range=(0.05, 0.5), p=1.0)
    pipeline = _compose(t)
    pipeline.set_random_seed(2)
    image = np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8)
    used = set()
    for _ in range(30):
        out = pipeline(image=image, bboxes=np.zeros((0, 4)), labels=[])["image"]
        changed = _pasted_mask(out, image)
        ys, xs = np.nonzero(changed)
        patch = out[ys.min() : ys.max() + 1, xs.min() : xs.max() + 1]
        colours = np.unique(patch.reshape(-1, 3), axis=0)
        assert (
            len(colours) == 1 and tuple(int(v) for v in colours[0]) in FOLDER_COLOURS
        )  # one image, whole rect
        used.add(tuple(int(v) for v in patch[0, 0]))
        area = changed.sum() / (H * W)
        assert 0.05 - 0.01 <= area <= 0.5 + 0.01
    assert used == set(FOLDER_COLOURS)


def test_avoid_boxes_places_the_patch_off_every_box(folder):
    t = CutMix(folder=folder, area_range=(0.05, 0.3), avoid_boxes=True, p=1.0)
    pipeline = _compose(t)
    pipeline.set_random_seed(3)
    rng = np.random.default_rng(5)
    pasted = 0
    for _ in range(20):
        image, boxes, labels = rectangles_scene(H, W, 3, rng, min_size=30, max_size=60)
        out = pipeline(image=image, bboxes=boxes, labels=labels)
        changed = _pasted_mask(out["image"], image)
        pasted += changed.any()
        for x0, y0, x1, y1 in boxes.astype(int):
            assert not changed[y0:y1, x0:x1].any()
        np.testing.assert_allclose(out["bboxes"], boxes, atol=1e-3)
    assert pasted >= 15


def test_generated_textures_without_a_folder():
    t = CutMix(folder=None, area_range=(0.2, 0.2), p=1.0)
    pipeline = _compose(t)
    pipeline.set_random_seed(0)
    image = np.zeros((H, W, 3), np.uint8)
    out = pipeline(image=image, bboxes=np.zeros((0, 4)), labels=[])["image"]
    x0, y0, x1, y1 = t.params["rect"]
    assert (x1 - x0, y1 - y0) == (round(W * 0.2**0.5), round(H * 0.2**0.5))
    assert out[y0:y1, x0:x1].std() > 5  # a texture, not a flat fill
    outside = np.ones((H, W), bool)
    outside[y0:y1, x0:x1] = False
    assert not out[outside].any()


def test_area_fraction_is_beta_distributed():
    t = CutMix(folder=None, area_range=(1e-6, 1.0), beta=(1.0, 1.0), p=1.0)
    t.set_random_seed(7)
    draws = np.array([t._draw_fraction() for _ in range(4000)])
    # Beta(1, 1) is uniform: compare deciles.
    counts = np.histogram(draws, bins=10, range=(0, 1))[0]
    chi2 = ((counts - 400) ** 2 / 400).sum()
    assert chi2 < 27.88  # 9 dof, p = 0.001
    t2 = CutMix(folder=None, area_range=(0.1, 0.3), p=1.0)
    t2.set_random_seed(7)
    clipped = np.array([t2._draw_fraction() for _ in range(500)])
    assert clipped.min() == 0.1 and clipped.max() == 0.3


def test_image_folder_is_lazy_and_bounded(folder):
    images = ImageFolder(folder, cache_size=2)
    assert len(images) == 3 and len(images._cache) == 0
    for i in [0, 1, 2, 0, 2, 1]:
        assert tuple(images.get(i)[0, 0]) == FOLDER_COLOURS[i]
        assert len(images._cache) <= 2


def test_bad_folders_and_parameters(tmp_path):
    with pytest.raises(DetservoError, match="not found"):
        CutMix(folder=tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DetservoError, match="no images"):
        CutMix(folder=tmp_path / "empty")
    for kwargs in ({"area_range": (0.5, 0.2)}, {"beta": (0, 1)}, {"min_visibility": 0.0}, {"p": 2}):
        with pytest.raises(ValueError, match="CutMix"):
            CutMix(**kwargs)
