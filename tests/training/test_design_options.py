"""The detector design options of a recipe: a 4:3 SSDlite input, an IoU box loss beside
smooth L1, and a moving average of the weights."""

import math

import pytest
import torch
from torchvision.models.detection.image_list import ImageList

from detservo.errors import DetservoError
from detservo.training.box_loss import with_iou_loss
from detservo.training.ema import WeightAverage
from detservo.training.loop import train
from detservo.training.registry import build_model

from .test_training import SSD, recipe

SCALES = (0.03, 0.5)


def test_a_4_3_input_scales_x_and_y_alike():
    """At 427 x 320 a 640 x 480 frame is scaled by 2/3 in both axes (a square box stays
    square); the square 320 input scales x by 1/2 and y by 2/3."""
    wide = build_model(SSD, 3, 320, SCALES, input_width=427)
    square = build_model(SSD, 3, 320, SCALES)
    assert wide.transform.fixed_size == (427, 320)
    frame = torch.rand(3, 480, 640)
    target = {"boxes": torch.tensor([[64.0, 48.0, 128.0, 112.0]]), "labels": torch.tensor([1])}
    images, (scaled,) = wide.transform([frame], [dict(target)])
    assert tuple(images.tensors.shape[-2:]) == (320, 427)
    w, h = (scaled["boxes"][0, 2:] - scaled["boxes"][0, :2]).tolist()
    assert w == pytest.approx(64 * 427 / 640, rel=1e-6) and h == pytest.approx(64 * 320 / 480)
    assert w / h == pytest.approx(1.0, abs=2e-3)
    _, (squashed,) = square.transform([frame], [dict(target)])
    w, h = (squashed["boxes"][0, 2:] - squashed["boxes"][0, :2]).tolist()
    assert (w, h) == pytest.approx((32.0, 42.6667), rel=1e-4)
    # feature maps ceil(427 / 16) = 27 wide, then halved (rounding up): 14, 7, 4, 2, 1
    wide.eval()
    with torch.no_grad():
        feats = list(wide.backbone(images.tensors).values())
    assert [tuple(f.shape[-2:]) for f in feats] == [
        (20, 27),
        (10, 14),
        (5, 7),
        (3, 4),
        (2, 2),
        (1, 1),
    ]
    anchors = wide.anchor_generator(ImageList(images.tensors, [(320, 427)]), feats)[0]
    assert len(anchors) == 6 * (20 * 27 + 10 * 14 + 5 * 7 + 3 * 4 + 2 * 2 + 1)
    wide.load_state_dict(square.state_dict())  # same shapes: the square model's weights load
    with torch.no_grad():
        (det,) = wide([frame])
    assert det["boxes"].numel() == 0 or (
        det["boxes"][:, 2].max() <= 640 and det["boxes"][:, 3].max() <= 480
    )


def test_input_width_is_checked():
    with pytest.raises(DetservoError, match="input_width >= 64"):
        build_model(SSD, 3, 320, input_width=40)
    with pytest.raises(DetservoError, match="SSDlite models only"):
        build_model("fasterrcnn_mobilenet_v3_large_fpn", 3, 320, input_width=427)


def _loss_for(kind: str, regression: list[float]) -> dict:
    """The SSD losses of one default box (0, 0, 10, 10) matched to the ground truth
    (0, 0, 10, 10), the head predicting the encoded offsets ``regression``; a second,
    unmatched default box is background."""
    model = with_iou_loss(build_model(SSD, 1, 320, SCALES), kind)
    anchors = torch.tensor([[0.0, 0.0, 10.0, 10.0], [20.0, 20.0, 30.0, 30.0]])
    outputs = {
        "bbox_regression": torch.tensor([[regression, [0.0] * 4]]),
        "cls_logits": torch.zeros(1, 2, 2),
    }
    targets = [{"boxes": torch.tensor([[0.0, 0.0, 10.0, 10.0]]), "labels": torch.tensor([1])}]
    return model.compute_loss(targets, outputs, [anchors], [torch.tensor([0, -1])])


def test_giou_loss_of_hand_computed_boxes():
    # encoded dx = 10 (x - x_a) / w_a: 0.1 moves the box by 0.1 px. IoU = 99 / 101 and the
    # enclosing box is the union, so GIoU = IoU; smooth L1 = 0.5 * 0.1^2 (beta 1)
    shifted = _loss_for("giou", [0.1, 0.0, 0.0, 0.0])
    assert shifted["box_iou"].item() == pytest.approx(1 - 99 / 101, rel=1e-5)
    assert shifted["bbox_regression"].item() == pytest.approx(0.005, rel=1e-5)
    # dx = 20: the box (20, 0, 30, 10), disjoint from the truth; enclosing box 30 x 10,
    # union 200: GIoU = 0 - 100 / 300, loss 4 / 3
    assert _loss_for("giou", [20.0, 0.0, 0.0, 0.0])["box_iou"].item() == pytest.approx(
        4 / 3, rel=1e-5
    )
    assert _loss_for("giou", [0.0] * 4)["box_iou"].item() == pytest.approx(0.0, abs=1e-6)


def test_diou_and_ciou_add_the_centre_and_aspect_terms():
    # dw = 5 log(w / w_a): log(2) * 5 doubles the width about the centre: box (-5, 0, 15, 10).
    # IoU 100 / 200; enclosing box 20 x 10: centre distance 0, so DIoU = IoU;
    # CIoU adds alpha v, v = (4 / pi^2)(atan(1) - atan(2))^2, alpha = v / (1 - IoU + v)
    wider = [0.0, 0.0, 5 * math.log(2.0), 0.0]
    assert _loss_for("diou", wider)["box_iou"].item() == pytest.approx(0.5, rel=1e-5)
    v = 4 / math.pi**2 * (math.atan(1.0) - math.atan(2.0)) ** 2
    alpha = v / (1 - 0.5 + v)
    assert _loss_for("ciou", wider)["box_iou"].item() == pytest.approx(0.5 + alpha * v, rel=1e-4)
    # shifted by 2 px: centre distance 2, enclosing diagonal^2 = 12^2 + 10^2
    moved = _loss_for("diou", [2.0, 0.0, 0.0, 0.0])["box_iou"].item()
    assert moved == pytest.approx(1 - 80 / 120 + 4 / 244, rel=1e-5)


def test_iou_loss_is_checked_and_only_for_ssd():
    with pytest.raises(DetservoError, match="unknown iou_loss"):
        with_iou_loss(build_model(SSD, 1, 320), "l1")
    with pytest.raises(DetservoError, match="SSD models only"):
        with_iou_loss(torch.nn.Linear(2, 2), "giou")


def test_the_weight_average_follows_its_equation():
    model = torch.nn.Sequential(torch.nn.Linear(2, 1, bias=False), torch.nn.BatchNorm1d(1))
    with torch.no_grad():
        model[0].weight.fill_(1.0)
    average = WeightAverage(model, decay=0.9, ramp_steps=2)
    d1 = 0.9 * (1 - math.exp(-1 / 2))
    assert average.decay_at(1) == pytest.approx(d1)
    with torch.no_grad():
        model[0].weight.fill_(3.0)
    model[1].num_batches_tracked.fill_(5)
    average.update(model, 1)
    expected = d1 * 1.0 + (1 - d1) * 3.0
    assert average.model[0].weight.flatten().tolist() == pytest.approx([expected] * 2)
    assert average.model[1].num_batches_tracked.item() == 5  # integers are copied
    assert not any(p.requires_grad for p in average.model.parameters())
    assert model[0].weight.requires_grad  # the trained model is untouched


def test_a_run_with_ema_keeps_and_resumes_both_weights(tiny, tmp_path):
    """best.pt / last.pt hold the average as ``model`` (what is validated and exported)
    and the trained weights as ``train_model``; a resumed run continues both exactly."""
    from detservo.training.checkpoint import load_checkpoint

    ema = {"decay": 0.5, "ramp_steps": 1}
    straight = train(tiny, recipe(epochs=2, ema=ema), tmp_path / "a", max_steps_per_epoch=2)
    run = tmp_path / "b"
    train(tiny, recipe(epochs=1, ema=ema), run, max_steps_per_epoch=2)
    resumed = train(tiny, recipe(epochs=2, ema=ema), run, resume=True, max_steps_per_epoch=2)
    a, b = straight.model.state_dict(), resumed.model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    ck = load_checkpoint(run / "weights" / "last.pt")
    assert all(torch.equal(ck["model"][k], b[k]) for k in b)
    assert any(not torch.equal(ck["model"][k], ck["train_model"][k]) for k in b)
    rows = (run / "metrics.csv").read_text().splitlines()
    header = rows[0].split(",")
    for line in rows[1:]:  # the trained weights are validated beside the average
        values = dict(zip(header, line.split(","), strict=True))
        assert 0 <= float(values["raw_map50"]) <= 1 and 0 <= float(values["map50"]) <= 1
    with pytest.raises(DetservoError, match="ema"):
        train(tiny, recipe(epochs=3), run, resume=True, max_steps_per_epoch=2)


def test_a_4_3_run_with_an_iou_loss_exports_and_trains_on(tiny, tmp_path):
    """A run at a 4:3 input with an IoU loss exports at 4:3, giving torch's
    detections (the export's parity check), and its export is a start for another run."""
    from detservo.export.onnx_export import export_checkpoint

    run = tmp_path / "r"
    train(
        tiny,
        recipe(epochs=1, input_size=96, input_width=128, iou_loss="ciou"),
        run,
        max_steps_per_epoch=1,
    )
    card = export_checkpoint(run / "weights" / "last.pt", tmp_path / "m.onnx")
    assert (card["input"]["width"], card["input"]["height"]) == (128, 96)
    assert card["parity"]["detections_compared"] > 0
    again = train(
        tiny,
        recipe(epochs=1, input_size=96, input_width=128, weights=str(tmp_path / "m.onnx")),
        tmp_path / "s",
        max_steps_per_epoch=1,
    )
    assert again.last_epoch == 1
