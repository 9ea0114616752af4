"""FCOS on SSDlite's MobileNetV3: the backbone it inherits, its pyramid, its input, its export."""

import json

import pytest
import torch

from detservo.datasets.canonical import load
from detservo.errors import DetservoError
from detservo.export.torch_model import load_torch_model
from detservo.training.backbone_transfer import ssdlite_backbone_as_fpn_body
from detservo.training.fcos_mobilenet import LITE_NAME, NAME, STRIDES
from detservo.training.init_weights import init_weights
from detservo.training.loop import train
from detservo.training.registry import adapt_state_dict, build_model, coco_state_dict
from tests.training.test_backbone_transfer import SSD, _random_ssdlite
from tests.training.test_training import recipe

BOTH = pytest.mark.parametrize("name", [NAME, LITE_NAME])


def _fcos_from(ssd, name, input_size=320):
    torch.manual_seed(1)
    fcos = build_model(name, 3, input_size)
    copied, kept = adapt_state_dict(fcos, ssdlite_backbone_as_fpn_body(ssd.state_dict(), fcos))
    return fcos.eval(), copied, kept


@BOTH
def test_an_ssdlite_backbone_fills_the_whole_body_and_computes_what_it_did(name):
    """Same reduced tail and BatchNorm epsilon as SSDlite: every body tensor is copied, and
    the stride-32 tap is SSDlite's last backbone map, the stride-8 tap its block 6."""
    ssd = _random_ssdlite()
    fcos, copied, kept = _fcos_from(ssd, name)
    assert not [k for k in kept if k.startswith("backbone.body.")]
    assert not [k for k in copied if not k.startswith("backbone.body.")]
    x = torch.randn(2, 3, 128, 192)
    with torch.no_grad():
        c5 = ssd.backbone.features[1](ssd.backbone.features[0](x))
        stride8 = ssd.backbone.features[0][:7](x)
        taps = fcos.backbone.body(x)
    torch.testing.assert_close(taps["stride32"], c5)
    torch.testing.assert_close(taps["stride8"], stride8)


@BOTH
@pytest.mark.parametrize("input_size", [240, 320, 480])
def test_every_level_places_its_points_at_its_stride(name, input_size):
    """A 640 x 480 frame: each pyramid map is the padded input / s_l cells, and the points
    FCOS assigns boxes to are s_l apart and s_l wide (the assignment's size ranges are
    4 s_l to 8 s_l, so a wrong spacing would train each level on the wrong boxes)."""
    fcos = build_model(name, 3, input_size).eval()
    images, _ = fcos.transform([torch.rand(3, 480, 640)])
    with torch.no_grad():
        maps = list(fcos.backbone(images.tensors).values())
    points = fcos.anchor_generator(images, maps)[0]
    h, w = images.tensors.shape[-2:]
    start = 0
    for stride, fmap in zip(STRIDES, maps, strict=True):
        fh, fw = fmap.shape[-2:]
        assert (fh * stride, fw * stride) == (h, w)
        level = points[start : start + fh * fw]
        start += fh * fw
        centres = (level[:, :2] + level[:, 2:]) / 2
        assert torch.allclose(level[:, 2] - level[:, 0], torch.tensor(float(stride)))
        assert float(centres[1, 0] - centres[0, 0]) == stride
        assert float(centres[fw, 1] - centres[0, 1]) == stride
    assert start == len(points)


def test_a_640_by_480_frame_keeps_its_aspect():
    fcos = build_model(NAME, 3, 320).eval()
    images, _ = fcos.transform([torch.rand(3, 480, 640)])
    ((h, w),) = images.image_sizes
    assert h == 320 and abs(w - 320 * 4 / 3) < 1


def test_there_are_no_coco_weights_for_it():
    with pytest.raises(DetservoError, match="no COCO weights") as info:
        coco_state_dict(NAME)
    assert "\n" not in str(info.value)


def test_the_lite_towers_are_separable_and_the_rest_is_the_same():
    """The lite model differs only in its two towers: per layer a depthwise 3 x 3 (9 c
    weights) and a pointwise 1 x 1 (c^2 + c), against the dense 3 x 3's 9 c^2 + c."""
    dense, lite = build_model(NAME, 3, 320), build_model(LITE_NAME, 3, 320)
    c = dense.backbone.out_channels
    towers = ("head.classification_head.conv.", "head.regression_head.conv.")
    rest = {k: v.shape for k, v in dense.state_dict().items() if not k.startswith(towers)}
    assert rest == {k: v.shape for k, v in lite.state_dict().items() if not k.startswith(towers)}
    for tower in (lite.head.classification_head.conv, lite.head.regression_head.conv):
        convs = [m for m in tower if isinstance(m, torch.nn.Conv2d)]
        assert [m.groups for m in convs] == [c, 1] * (len(convs) // 2)
        weights = sum(
            m.weight.numel() + (m.bias.numel() if m.bias is not None else 0) for m in convs
        )
        assert weights == len(convs) // 2 * (9 * c + c * c + c)


@pytest.mark.slow
def test_it_trains_from_an_ssdlite_export_and_exports_with_parity(exported, toy_ds, tiny, tmp_path):
    """init_weights hands the export's whole backbone over; a training step runs; the
    export (the points-raw graph) matches torch on the sample frames."""
    from detservo.export.onnx_export import export_checkpoint

    path, _ = exported
    rec = recipe(model=NAME, input_size=96, weights=str(path), epochs=1)
    note = init_weights(build_model(NAME, 3, 96), rec, load(toy_ds), explicit_train=False)
    assert f"{SSD} backbone copied" in note
    run = tmp_path / "r"
    assert train(tiny, rec, run, max_steps_per_epoch=1).history
    start = json.loads((run / "train_log.jsonl").read_text().splitlines()[0])
    assert f"{SSD} backbone copied" in start["weights"]
    card = export_checkpoint(run / "weights" / "last.pt", tmp_path / "fcos.onnx")
    assert card["graph"] == "points-raw" and card["model_name"] == NAME
    assert card["parity"]["max_box_diff_px"] < 0.01
    # training on from the export: the whole model rebuilt, its BatchNorm unfolded, and the
    # rebuilt network computes what the checkpoint's did (heads shared by the levels, GroupNorm)
    again = recipe(model=NAME, input_size=96, weights=str(tmp_path / "fcos.onnx"), epochs=1)
    rebuilt = build_model(NAME, 3, 96)
    note = init_weights(rebuilt, again, load(toy_ds), explicit_train=False)
    assert "BatchNorm layers unfolded" in note and " 0 re-initialised" in note
    original, _ = load_torch_model(run / "weights" / "last.pt")
    x = torch.rand(1, 3, 96, 128) * 2 - 1  # a normalised input the statistics were not taken on
    original.eval(), rebuilt.eval()
    with torch.no_grad():
        heads = [m.head(list(m.backbone(x).values())) for m in (original, rebuilt)]
    for key in ("cls_logits", "bbox_regression", "bbox_ctrness"):
        torch.testing.assert_close(heads[1][key], heads[0][key], atol=1e-4, rtol=1e-4)
    norms = [k for k, m in original.named_modules() if isinstance(m, torch.nn.GroupNorm)]
    assert len(norms) == 4
    for k in norms:  # read from the Mul and Add after each InstanceNormalization
        for p in ("weight", "bias"):
            assert torch.equal(rebuilt.state_dict()[f"{k}.{p}"], original.state_dict()[f"{k}.{p}"])
    w = "backbone.body.0.0.weight"  # the folded weight, not the checkpoint's: not a copy
    assert not torch.allclose(original.state_dict()[w], rebuilt.state_dict()[w], atol=1e-3)
