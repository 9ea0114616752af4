"""SSDlite's MobileNetV3 in an FPN body: the fast tier's backbone as an R-CNN's start."""

import json

import pytest
import torch

from detservo.datasets.canonical import load
from detservo.errors import ConfigError, DetservoError
from detservo.training.backbone_transfer import SSDLITE_BN_EPS, ssdlite_backbone_as_fpn_body
from detservo.training.init_weights import init_weights
from detservo.training.loop import train
from detservo.training.onnx_weights import unfold_onnx
from detservo.training.registry import adapt_state_dict, build_model, set_roi_samples
from tests.training.test_onnx_weights import _frames, _inputs
from tests.training.test_training import recipe

SSD = "ssdlite320_mobilenet_v3_large"
RCNN = "fasterrcnn_mobilenet_v3_large_fpn"
C4 = 13  # MobileNetV3-Large's last stride-2 block


def _random_ssdlite(seed=0):
    torch.manual_seed(seed)
    ssd = build_model(SSD, 3, 320)
    with torch.no_grad():  # statistics other than (0, 1), so a mis-assigned BatchNorm shows
        for mod in ssd.modules():
            if isinstance(mod, torch.nn.BatchNorm2d):
                mod.running_mean.normal_(0, 0.1)
                mod.running_var.uniform_(0.5, 2.0)
                mod.bias.normal_(0, 0.2)
    return ssd.eval()


def _transferred_prefix(rcnn):
    """Blocks 0..12 and the C4 block's expansion of the R-CNN body: SSDlite's features.0."""
    body = rcnn.backbone.body
    return torch.nn.Sequential(*[body[str(i)] for i in range(C4)], body[str(C4)].block[0])


@pytest.mark.parametrize("name", [RCNN, "fasterrcnn_mobilenet_v3_large_320_fpn"])
def test_copied_blocks_compute_what_they_computed_in_ssdlite(name):
    ssd = _random_ssdlite()
    rcnn = build_model(name, 3, 240)
    adapt_state_dict(rcnn, ssdlite_backbone_as_fpn_body(ssd.state_dict(), rcnn))
    rcnn.eval()
    x = torch.randn(2, 3, 96, 128)
    with torch.no_grad():
        expected = ssd.backbone.features[0](x)
        got = _transferred_prefix(rcnn)(x)
        # and on through the C4 block's depthwise and squeeze-excite layers
        expected_dw = ssd.backbone.features[1][0][:2](expected)
        got_dw = rcnn.backbone.body[str(C4)].block[1:3](got)
    torch.testing.assert_close(got, expected)
    torch.testing.assert_close(got_dw, expected_dw)
    ssd_eps = {m.eps for m in ssd.backbone.modules() if isinstance(m, torch.nn.BatchNorm2d)}
    rcnn_eps = {m.eps for m in rcnn.backbone.modules() if isinstance(m, torch.nn.BatchNorm2d)}
    assert ssd_eps == {SSDLITE_BN_EPS} and rcnn_eps == {1e-5}  # why the variances are shifted


def test_the_halved_tail_and_the_detection_layers_stay_fresh():
    ssd = _random_ssdlite()
    torch.manual_seed(1)
    rcnn = build_model(RCNN, 3, 240)
    before = {k: v.clone() for k, v in rcnn.state_dict().items()}
    copied, kept = adapt_state_dict(rcnn, ssdlite_backbone_as_fpn_body(ssd.state_dict(), rcnn))
    weights = [k for k in before if not k.endswith("num_batches_tracked")]

    def block(key):
        return int(key.split(".")[2]) if key.startswith("backbone.body.") else None

    for key in weights:
        i = block(key)
        whole = i is not None and i < C4
        c4_front = i == C4 and key.split(".")[4] in ("0", "1", "2")  # expand, depthwise, SE
        assert (key in copied) == (whole or c4_front), key
    # SSDlite without ImageNet weights has a C5 of 80 channels, torchvision's R-CNN 160
    assert rcnn.state_dict()["backbone.body.16.0.weight"].shape[1] == 160
    assert set(kept) == set(before) - set(copied)
    for key in kept:
        assert torch.equal(rcnn.state_dict()[key], before[key]), key


@pytest.mark.slow
def test_an_rcnn_trains_from_an_ssdlite_export(exported, toy_ds, tiny, tmp_path):
    """init_weights unfolds the export and hands its backbone over: the R-CNN's copied
    blocks compute what the unfolded SSDlite computes on the export's own input."""
    path, _ = exported
    frames = _frames(toy_ds)
    rec = recipe(model=RCNN, input_size=96, weights=str(path), epochs=1, roi_samples=16)
    rcnn = build_model(RCNN, 3, 96)
    note = init_weights(rcnn, rec, load(toy_ds), explicit_train=False)
    assert f"{SSD} backbone copied" in note
    ssd = build_model(SSD, 3, 320)
    unfold_onnx(ssd, path, frames)
    x = _inputs(frames[:2], path)
    with torch.no_grad():
        torch.testing.assert_close(
            _transferred_prefix(rcnn.eval())(x), ssd.eval().backbone.features[0](x)
        )
    run = tmp_path / "r"
    result = train(tiny, rec, run, max_steps_per_epoch=1)
    assert result.history
    start = json.loads((run / "train_log.jsonl").read_text().splitlines()[0])
    assert f"{SSD} backbone copied" in start["weights"]
    with pytest.raises(
        DetservoError, match="gives its backbone to a model with an FPN body"
    ) as info:
        train(tiny, recipe(model="ssd300_vgg16", input_size=300, weights=str(path)), tmp_path / "v")
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_roi_samples_sets_the_box_heads_sample_per_image():
    rcnn = build_model(RCNN, 3, 96)
    set_roi_samples(rcnn, 16)
    labels = [torch.zeros(1000, dtype=torch.int64), torch.ones(1000, dtype=torch.int64)]
    positives, negatives = rcnn.roi_heads.fg_bg_sampler(labels)  # per image
    assert int(negatives[0].sum()) == 16 and int(positives[0].sum()) == 0
    assert int(positives[1].sum()) == 4  # torchvision's positive fraction 0.25 caps them
    with pytest.raises(DetservoError, match="R-CNN models only"):
        set_roi_samples(build_model(SSD, 3, 320), 16)
    with pytest.raises(ConfigError, match=r"roi_samples must be in \[1, 100000\]"):
        recipe(model=RCNN, roi_samples=0)


def test_an_rcnn_starts_from_an_ssdlite_checkpoint(ssd_checkpoint, toy_ds):
    from detservo.export.torch_model import load_torch_model

    ssd, _ = load_torch_model(ssd_checkpoint)
    rec = recipe(model=RCNN, input_size=96, weights=str(ssd_checkpoint))
    rcnn = build_model(RCNN, 3, 96)
    note = init_weights(rcnn, rec, load(toy_ds), explicit_train=False)
    assert "260 tensors copied" in note
    x = torch.randn(1, 3, 64, 96)
    with torch.no_grad():
        torch.testing.assert_close(_transferred_prefix(rcnn.eval())(x), ssd.backbone.features[0](x))
