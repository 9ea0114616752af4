"""HideAndSeek: hidden fraction, fill, grid geometry, cell-size distribution, boxes."""

from __future__ import annotations

import itertools

import albumentations as A
import numpy as np
import pytest

from detservo.augment import HideAndSeek

FILL = (101, 57, 201)
SIZES = (0, 16, 32, 44, 56)


def _compose(t, min_visibility=0.0):
    return A.Compose(
        [t],
        bbox_params=A.BboxParams(
            format="pascal_voc", label_fields=["labels"], min_visibility=min_visibility
        ),
    )


def _noise(h, w, seed=0):
    img = np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)
    img[(img == FILL).all(-1)] = 0  # no pixel equals the fill by chance
    return img


def _cells(length, size, ref=224):
    """Independent grid: cell j covers [round(j c), round((j + 1) c)) with c = size * length / ref."""
    c = size * length / ref
    edges, j = [0], 1
    while round(j * c) < length:
        edges.append(round(j * c))
        j += 1
    return [*edges, length]


def test_hidden_cells_are_half_the_grid_filled_with_the_fill_colour():
    h, w = 120, 160
    t = HideAndSeek(cell_sizes=SIZES, reference_size=224, hide_prob=0.5, fill=FILL, p=1.0)
    pipeline = _compose(t)
    pipeline.set_random_seed(0)
    image = _noise(h, w)
    sizes, fractions = [], []
    for _ in range(500):
        out = pipeline(image=image, bboxes=np.zeros((0, 4)), labels=[])["image"]
        hidden_px = (out == FILL).all(-1)
        # Pixels are either hidden (== fill) or untouched.
        np.testing.assert_array_equal(out[~hidden_px], image[~hidden_px])
        size = t.params["cell_size"]
        sizes.append(size)
        if size == 0:
            assert not hidden_px.any()
            continue
        xs, ys = _cells(w, size), _cells(h, size)
        states = []
        for y0, y1 in itertools.pairwise(ys):
            for x0, x1 in itertools.pairwise(xs):
                cell = hidden_px[y0:y1, x0:x1]
                assert cell.all() or not cell.any(), "a grid cell is partly hidden"
                states.append(bool(cell.all()))
        fractions.append(np.mean(states))
    assert abs(np.mean(fractions) - 0.5) <= 0.05
    counts = np.array([sizes.count(s) for s in SIZES])
    expected = 500 / len(SIZES)
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert chi2 < 18.47, counts  # chi-square, 4 dof, p = 0.001: uniform over the configured sizes


def test_cell_distribution_follows_a_custom_set():
    t = HideAndSeek(cell_sizes=(32, 32, 64), fill=FILL, p=1.0)
    pipeline = _compose(t)
    pipeline.set_random_seed(3)
    image = _noise(64, 64)
    sizes = []
    for _ in range(600):
        pipeline(image=image, bboxes=np.zeros((0, 4)), labels=[])
        sizes.append(t.params["cell_size"])
    share_32 = sizes.count(32) / len(sizes)
    assert set(sizes) == {32, 64}
    assert abs(share_32 - 2 / 3) < 0.06  # 3-sigma of a binomial(600, 2/3) is 0.058


def test_boxes_unchanged_by_default():
    t = HideAndSeek(cell_sizes=(56,), hide_prob=1.0, fill=FILL, p=1.0)  # hide everything
    boxes = np.array([[10, 10, 50, 40], [60, 20, 100, 90]], dtype=float)
    out = _compose(t)(image=_noise(120, 160), bboxes=boxes, labels=[3, 4])
    np.testing.assert_allclose(out["bboxes"], boxes, atol=1e-3)
    assert list(out["labels"]) == [3, 4]


def test_min_visibility_filters_on_the_visible_fraction():
    h, w = 160, 200
    t = HideAndSeek(cell_sizes=(16, 32), hide_prob=0.5, fill=FILL, min_visibility=0.6, p=1.0)
    pipeline = _compose(t)
    pipeline.set_random_seed(5)
    image = _noise(h, w, seed=1)
    rng = np.random.default_rng(2)
    kept_some = dropped_some = False
    for _ in range(40):
        x0 = rng.integers(0, w - 40, size=6)
        y0 = rng.integers(0, h - 40, size=6)
        boxes = np.stack(
            [x0, y0, x0 + rng.integers(8, 40, 6), y0 + rng.integers(8, 40, 6)], 1
        ).astype(float)
        out = pipeline(image=image, bboxes=boxes, labels=list(range(6)))
        hidden_px = (out["image"] == FILL).all(-1)
        for k, (bx0, by0, bx1, by1) in enumerate(boxes.astype(int)):
            visible = 1.0 - hidden_px[by0:by1, bx0:bx1].mean()
            kept = k in list(out["labels"])
            if abs(visible - 0.6) > 1e-9:
                assert kept == (visible >= 0.6), (k, visible, kept)
            kept_some |= kept
            dropped_some |= not kept
    assert kept_some and dropped_some


@pytest.mark.parametrize(
    "kwargs",
    [
        {"cell_sizes": ()},
        {"cell_sizes": (-1,)},
        {"hide_prob": 1.5},
        {"fill": (0, 0)},
        {"fill": (0, 0, 300)},
        {"min_visibility": 0.0},
        {"reference_size": 0},
    ],
)
def test_bad_parameters_are_refused_at_construction(kwargs):
    with pytest.raises(ValueError, match="HideAndSeek"):
        HideAndSeek(**kwargs)
