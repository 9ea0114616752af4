"""The distribution-edge detector: its losses against hand-computed cases, the
task-aligned assignment on a hand-built grid, its input and levels, and that it learns."""

import math

import numpy as np
import pytest
import torch
from torchvision.ops import box_iou

from detservo.training import dfl_losses
from detservo.training.backbone_transfer import ssdlite_backbone_as_fpn_body
from detservo.training.batchnorm import recalibrate_batchnorm
from detservo.training.dfl_detector import NAME, REG_MAX, STRIDES, level_points
from detservo.training.freeze import apply_freeze, parts
from detservo.training.registry import adapt_state_dict, build_model
from detservo.training.task_aligned import assign, candidates
from tests.studies import load_study
from tests.training.test_backbone_transfer import _random_ssdlite


def test_an_edge_distribution_on_two_bins_has_the_distance_between_them_as_expectation():
    """Mass 0.3 on bin 2 and 0.7 on bin 3: d = 0.3 * 2 + 0.7 * 3 = 2.7 strides."""
    probs = torch.zeros(4, REG_MAX + 1)
    probs[:, 2], probs[:, 3] = 0.3, 0.7
    logits = probs.clamp(min=1e-12).log().reshape(1, -1)
    d = dfl_losses.expected_distances(logits, REG_MAX)
    torch.testing.assert_close(d, torch.full((1, 4), 2.7))


def test_the_distribution_focal_loss_is_least_where_the_expectation_is_the_target():
    """For y = 2.7 the loss -(0.3 log p2 + 0.7 log p3) is minimal at p2 = 0.3, p3 = 0.7,
    where it is the entropy of (0.3, 0.7); any other split costs more."""
    target = torch.full((1, 4), 2.7)

    def loss_at(p3: float) -> float:
        probs = torch.full((4, REG_MAX + 1), 1e-12)
        probs[:, 2], probs[:, 3] = 1 - p3, p3
        logits = probs.log().reshape(1, -1)
        return float(dfl_losses.distribution_focal_loss(logits, target, REG_MAX)[0, 0])

    entropy = -(0.3 * math.log(0.3) + 0.7 * math.log(0.7))
    assert loss_at(0.7) == pytest.approx(entropy, abs=1e-5)
    assert loss_at(0.6) > loss_at(0.7) and loss_at(0.8) > loss_at(0.7)


def test_boxes_and_distances_are_inverse_and_a_distance_is_to_the_edge():
    points = torch.tensor([[12.0, 20.0]])
    box = torch.tensor([[2.0, 4.0, 30.0, 21.0]])
    d = dfl_losses.boxes_to_distances(points, box)
    torch.testing.assert_close(d, torch.tensor([[10.0, 16.0, 18.0, 1.0]]))
    torch.testing.assert_close(dfl_losses.distances_to_boxes(points, d), box)


def test_the_quality_focal_loss_is_cross_entropy_scaled_by_the_squared_gap():
    """x = 0 (sigma 0.5), q = 0.9: BCE = -(0.9 log 0.5 + 0.1 log 0.5) = log 2, times 0.4^2."""
    loss = dfl_losses.quality_focal_loss(torch.tensor([0.0]), torch.tensor([0.9]))
    assert float(loss) == pytest.approx(math.log(2) * 0.16)
    at_target = dfl_losses.quality_focal_loss(
        torch.tensor([math.log(0.9 / 0.1)]), torch.tensor([0.9])
    )
    assert float(at_target) < 1e-12 + 1e-9


def _grid(width=64, height=64):
    """Points of a 64 x 64 input at strides 8, 16, 32 and their strides."""
    pts, strides = [], []
    for s in STRIDES:
        p = level_points(height // s, width // s, s)
        pts.append(p)
        strides.append(torch.full((p.shape[0],), float(s)))
    return torch.cat(pts), torch.cat(strides)


def test_points_sit_at_cell_centres_row_major():
    p = level_points(2, 3, 8)
    expected = [[4, 4], [12, 4], [20, 4], [4, 12], [12, 12], [20, 12]]
    torch.testing.assert_close(p, torch.tensor(expected, dtype=torch.float32))


def test_candidates_are_the_points_inside_a_box_that_can_reach_its_edges():
    """A 40 x 40 box at (4, 4)-(44, 44) holds the stride-8 centres 12 ... 36 (4 x 4 of
    them: 4 and 44 lie on its edges), the stride-16 centres 8, 24, 40 (3 x 3) and the
    stride-32 centre 16 (1). With R = 2 bins a stride-8 point reaches 16 px, and every
    stride-8 point inside is farther than that from some edge."""
    points, strides = _grid()
    box = torch.tensor([[4.0, 4.0, 44.0, 44.0]])
    found = candidates(points, strides, box, reg_max=REG_MAX)[0]
    assert [int(found[strides == s].sum()) for s in STRIDES] == [16, 9, 1]
    short = candidates(points, strides, box, reg_max=2)[0]
    assert int(short[strides == 8].sum()) == 0 and int(short[strides == 32].sum()) == 1


def test_a_box_between_point_centres_still_gets_the_nearest_finest_point():
    """A 3 x 3 box at (5, 5)-(8, 8) holds no centre (stride-8 centres are at 4, 12, ...):
    it trains the stride-8 point at (4, 4), the one nearest its centre (6.5, 6.5)."""
    points, strides = _grid()
    found = candidates(points, strides, torch.tensor([[5.0, 5.0, 8.0, 8.0]]), REG_MAX)[0]
    assert int(found.sum()) == 1
    torch.testing.assert_close(points[found][0], torch.tensor([4.0, 4.0]))


def test_the_best_aligned_points_become_positives_with_their_iou_as_target():
    """Two candidates predict the box exactly (IoU 1) with scores 0.9 and 0.3, the other
    candidates a box of IoU 1/4: with top-k 2 the exact ones win; the best aligned gets the
    target max IoU = 1, the other t / t_max = 0.3 / 0.9; no point outside the box is positive."""
    points, strides = _grid()
    gt = torch.tensor([[16.0, 16.0, 48.0, 48.0]])
    pred = torch.tensor([[16.0, 16.0, 32.0, 32.0]]).repeat(points.shape[0], 1)
    exact = torch.nonzero((points[:, 0] == 28) & (points[:, 1] == 28) & (strides == 8)).flatten()
    other = torch.nonzero((points[:, 0] == 36) & (points[:, 1] == 36) & (strides == 8)).flatten()
    pred[exact], pred[other] = gt, gt
    scores = torch.full((points.shape[0], 2), 0.5)
    scores[exact, 1], scores[other, 1] = 0.9, 0.3
    a = assign(points, strides, scores, pred, gt, torch.tensor([1]), REG_MAX, topk=2)
    assert set(torch.nonzero(a.positive).flatten().tolist()) == {int(exact), int(other)}
    assert float(a.quality[exact]) == pytest.approx(1.0)
    assert float(a.quality[other]) == pytest.approx(0.3 / 0.9)
    assert int(a.label[exact]) == 1
    torch.testing.assert_close(a.box[exact], gt)


def test_a_point_wanted_by_two_boxes_trains_the_one_its_box_overlaps_most():
    points, strides = _grid()
    gts = torch.tensor([[0.0, 0.0, 40.0, 40.0], [8.0, 8.0, 48.0, 48.0]])
    shared = torch.nonzero((points[:, 0] == 20) & (points[:, 1] == 20) & (strides == 8)).flatten()
    pred = torch.tensor([[0.0, 0.0, 1.0, 1.0]]).repeat(points.shape[0], 1)
    pred[shared] = torch.tensor([8.0, 8.0, 46.0, 46.0])  # mostly the second box
    scores = torch.full((points.shape[0], 1), 0.5)
    a = assign(points, strides, scores, pred, gts, torch.tensor([0, 0]), REG_MAX, topk=1)
    assert bool(a.positive[shared])
    ious = box_iou(pred[shared], gts)[0]
    assert ious[1] > ious[0]
    torch.testing.assert_close(a.box[shared], gts[1:2])


def test_an_image_without_boxes_has_no_positives():
    points, strides = _grid()
    a = assign(
        points,
        strides,
        torch.rand(points.shape[0], 2),
        torch.rand(points.shape[0], 4),
        torch.zeros(0, 4),
        torch.zeros(0, dtype=torch.long),
        REG_MAX,
    )
    assert not a.positive.any() and float(a.quality.sum()) == 0


def test_a_640_by_480_frame_keeps_its_aspect_and_levels_tile_the_padded_input():
    model = build_model(NAME, 3, 320).eval()
    batch, _ = model.transform([torch.rand(3, 480, 640)])
    ((h, w),) = batch.image_sizes
    assert h == 320 and abs(w - 320 * 4 / 3) < 1
    with torch.no_grad():
        boxes, scores, sizes = model.points_outputs(batch.tensors)
    ph, pw = batch.tensors.shape[-2:]
    assert sizes == [(ph // s) * (pw // s) for s in STRIDES]
    assert boxes.shape == (sum(sizes), 4) and scores.shape == (sum(sizes), 3)


def test_an_ssdlite_backbone_fills_the_body_and_freezing_knows_the_parts():
    ssd = _random_ssdlite()
    model = build_model(NAME, 3, 320)
    _, kept = adapt_state_dict(model, ssdlite_backbone_as_fpn_body(ssd.state_dict(), model))
    assert not [k for k in kept if k.startswith("backbone.body.")]
    assert set(parts(model)) == {"backbone", "neck", "head"}
    apply_freeze(model, "head")
    assert not any(p.requires_grad for p in model.backbone.parameters())
    assert all(p.requires_grad for p in model.head.parameters())


def test_eval_detections_are_the_points_own_boxes_and_scores():
    """Every detection is one point's decoded, clipped box with that point's class score,
    and the image-pixel boxes are the input-pixel ones scaled back."""
    torch.manual_seed(0)
    model = build_model(NAME, 3, 128).eval()
    model.score_thresh = 0.0
    image = torch.rand(3, 96, 128)
    with torch.no_grad():
        det = model([image])[0]
        batch, _ = model.transform([image])
        boxes, scores, _ = model.points_outputs(batch.tensors)
    h, w = batch.image_sizes[0]
    scale = torch.tensor([128 / w, 96 / h, 128 / w, 96 / h])
    boxes = torch.stack(
        [
            boxes[:, 0].clamp(0, w),
            boxes[:, 1].clamp(0, h),
            boxes[:, 2].clamp(0, w),
            boxes[:, 3].clamp(0, h),
        ],
        1,
    )
    assert 0 < len(det["boxes"]) <= model.detections_per_img
    for box, label, score in zip(det["boxes"], det["labels"], det["scores"], strict=True):
        hit = torch.nonzero((scores[:, label - 1] - score).abs() < 1e-6).flatten()
        assert any(torch.allclose(boxes[i] * scale, box, atol=1e-3) for i in hit)


def test_it_learns_a_box_it_is_shown():
    """Fitting one image with one object: the loss falls and, BatchNorm re-estimated on
    that image (as training does before validation), the top detection finds the box at
    IoU > 0.7 with its class."""
    torch.manual_seed(0)
    model = build_model(NAME, 3, 128)
    image = torch.rand(3, 96, 128) * 0.2
    image[:, 30:70, 40:90] = 0.9
    target = {"boxes": torch.tensor([[40.0, 30.0, 90.0, 70.0]]), "labels": torch.tensor([2])}
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(60):
        model.train()
        loss = sum(model([image], [target]).values())
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0]
    recalibrate_batchnorm(model, [([image, image], [target, target], None)], [], "cpu", 1)
    model.eval()
    with torch.no_grad():
        det = model([image])[0]
    assert int(det["labels"][0]) == 2
    assert float(box_iou(det["boxes"][:1], target["boxes"])[0, 0]) > 0.7


def test_tiny_reach_ceiling_is_the_hull_iou_by_hand():
    """Stride-8 centres lie at 4, 12, 20, ... px. [1, 1, 5, 5] holds (4, 4): it may train
    a point whose distances reach every edge. [5, 5, 7, 7] (2 x 2) holds none; its nearest
    centre is (4, 4), and the best box containing (4, 4) and the box is [4, 4, 7, 7]:
    IoU* = 4 / 9. [13, 5, 19, 11] (6 x 6) lies between the centres 12 and 20 in x; the
    four around it are all 4 px (Chebyshev) from its centre and the first in row-major
    order, (12, 4), trains it: hull [12, 4, 19, 11], 49 px^2, IoU* = 36 / 49."""
    study = load_study("tiny_reach")
    boxes = np.array([[1, 1, 5, 5], [5, 5, 7, 7], [13, 5, 19, 11]], dtype=np.float64)
    held, ceiling = study.point_reach(boxes, 64, 64)
    assert held.tolist() == [True, False, False]
    np.testing.assert_allclose(ceiling, [1.0, 4 / 9, 36 / 49])


def test_a_base_for_more_classes_keeps_each_known_class_scores():
    """Weights of classes [a, b, c] into a model of [x, c, a, y, b]: every tensor carried
    and the class rows moved by name, so the new model scores a, b and c as the old one
    does on the same input, and x, y at the prior."""
    from detservo.training.dfl_detector import PRIOR
    from detservo.training.init_weights import class_rows_by_name

    torch.manual_seed(0)
    old = build_model(NAME, 3, 128).eval()
    new = build_model(NAME, 5, 128).eval()
    theirs, ours = ["a", "b", "c"], ["x", "c", "a", "y", "b"]
    copied, kept = adapt_state_dict(new, class_rows_by_name(old.state_dict(), new, theirs, ours))
    assert kept == [] and len(copied) == len(new.state_dict())
    x = torch.rand(1, 3, 128, 160)
    with torch.no_grad():
        old_cls = torch.cat([c for c, _, _, _ in old._levels(x)], dim=1)
        new_cls = torch.cat([c for c, _, _, _ in new._levels(x)], dim=1)
    for k, name in enumerate(theirs):
        torch.testing.assert_close(new_cls[..., ours.index(name)], old_cls[..., k])
    prior = torch.sigmoid(new_cls[..., [0, 3]])
    assert abs(prior.mean().item() - PRIOR) < 0.01
