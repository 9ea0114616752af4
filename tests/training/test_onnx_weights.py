"""Training from an exported model: BatchNorm unfolded back out of the ONNX graph."""

import json

import numpy as np
import pytest
import torch

from detservo.datasets.canonical import load
from detservo.errors import DetservoError
from detservo.export.graph import SSDRawGraph
from detservo.export.torch_model import load_torch_model
from detservo.training.loop import train
from detservo.training.onnx_weights import check_trainable, module_path, unfold_onnx
from detservo.training.registry import build_model
from tests.training.test_training import recipe

SSD = "ssdlite320_mobilenet_v3_large"


def _frames(toy_ds, n=6):
    split = load(toy_ds)["train"]
    return [split.read_image(i % len(split)) for i in range(n)]


def _inputs(frames, onnx_path):
    from detservo.export.runtime import OnnxModel

    rt = OnnxModel(onnx_path)
    return torch.from_numpy(np.concatenate([rt.preprocess(f) for f in frames]))


def test_module_path_follows_the_export_scopes():
    assert (
        module_path("/backbone/features.0/features.0.1/block/block.0/block.0.0/Conv")
        == "backbone.features.0.1.block.0.0"
    )
    assert (
        module_path("/head/classification_head/module_list.3/module_list.3.1/Conv")
        == "head.classification_head.module_list.3.1"
    )
    assert module_path("/backbone/extra.1/extra.1.0/extra.1.0.0/Conv") == "backbone.extra.1.0.0"
    # torchvision-full: the detector inside FullGraph, a head called once per pyramid level
    assert (
        module_path("/model/head/regression_head/conv/conv.0_2/Conv", "model")
        == "head.regression_head.conv.0"
    )
    assert (
        module_path("/model/head/classification_head/cls_logits_3/Conv", "model")
        == "head.classification_head.cls_logits"
    )


def test_unfolded_model_computes_what_the_checkpoint_does(exported, ssd_checkpoint, toy_ds):
    """Ground truth: the checkpoint the ONNX file was exported from, BatchNorm unfolded."""
    path, _ = exported
    original, _ = load_torch_model(ssd_checkpoint)
    rebuilt = build_model(SSD, 3, 320)
    report = unfold_onnx(rebuilt, path, _frames(toy_ds))
    assert report.convolutions == 98 and report.batchnorms == 70
    assert report.max_box_diff_px <= 0.05 and report.max_score_diff <= 1e-4
    # frames the statistics were not taken on: a noise frame and a flat grey one
    rng = np.random.default_rng(3)
    other = [
        rng.integers(0, 256, (120, 160, 3), dtype=np.uint8),
        np.full((120, 160, 3), 90, np.uint8),
    ]
    x = _inputs(other, path)
    with torch.no_grad():
        a = SSDRawGraph(original.eval(), 320, 320)(x[:1])
        b = SSDRawGraph(rebuilt.eval(), 320, 320)(x[:1])
    assert float((a[0] - b[0]).abs().max()) < 0.05
    assert float((a[1] - b[1]).abs().max()) < 1e-4
    # the conv weights are the folded ones, not the checkpoint's: unfolding is not a copy
    w0 = original.state_dict()["backbone.features.0.0.0.weight"]
    w1 = rebuilt.state_dict()["backbone.features.0.0.0.weight"]
    assert not torch.allclose(w0, w1, atol=1e-3)


def test_train_mode_on_the_calibration_images_equals_eval_mode(exported, toy_ds):
    """The statistics are those of the calibration images, so BatchNorm in train mode
    (normalising by the batch's mean and variance) changes nothing on that batch; with
    the unfolded identity statistics (mean 0, variance 1) it would."""
    path, _ = exported
    frames = _frames(toy_ds, n=6)
    x = _inputs(frames, path)
    model = build_model(SSD, 3, 320)
    unfold_onnx(model, path, frames)
    graph = SSDRawGraph(model.eval(), 320, 320)
    with torch.no_grad():
        eval_boxes, eval_scores = graph(x)  # the graph decodes the batch's first image only
        model.train()
        train_boxes, train_scores = graph(x)
    assert float((eval_boxes - train_boxes).abs().max()) < 0.05
    assert float((eval_scores - train_scores).abs().max()) < 1e-4
    # the same check fails with the statistics moved away from the batch's
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.zero_()
                m.running_var.fill_(1.0)
        model.eval()
        moved = graph(x)
    assert float((eval_scores - moved[1]).abs().max()) > 1e-2


def test_a_graph_of_another_shape_or_kind_is_refused(exported, toy_ds):
    path, _ = exported
    with pytest.raises(DetservoError, match=r"weight shape .* \(another class count") as info:
        unfold_onnx(build_model(SSD, 5, 320), path, _frames(toy_ds, 2))
    assert str(path) in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(DetservoError, match="no calibration images"):
        unfold_onnx(build_model(SSD, 3, 320), path, [])
    card_file = path.with_suffix(".json")
    card = json.loads(card_file.read_text())
    card["quantisation"] = {"calibration": "x"}
    card_file.write_text(json.dumps(card))
    with pytest.raises(DetservoError, match="INT8"):
        unfold_onnx(build_model(SSD, 3, 320), path, _frames(toy_ds, 2))


def test_a_graph_kind_it_cannot_read_is_refused_in_one_line(tmp_path):
    with pytest.raises(DetservoError, match="'yolo-raw' graph cannot be trained from") as info:
        check_trainable({"graph": "yolo-raw"}, tmp_path / "m.onnx")
    assert "m.onnx" in str(info.value) and "\n" not in str(info.value)
    check_trainable({"graph": "torchvision-full"}, tmp_path / "m.onnx")


def test_train_from_an_exported_model(exported, tiny, tmp_path):
    path, _ = exported
    with pytest.raises(DetservoError, match="ONNX model not found"):
        train(tiny, recipe(weights=str(tmp_path / "none.onnx")), tmp_path / "n")
    path.with_suffix(".json").rename(tmp_path / "card.json")
    with pytest.raises(DetservoError, match="model card not found"):
        train(tiny, recipe(weights=str(path)), tmp_path / "c")
    (tmp_path / "card.json").rename(path.with_suffix(".json"))
    run = tmp_path / "r"
    result = train(tiny, recipe(weights=str(path), epochs=1), run, max_steps_per_epoch=1)
    assert result.history
    start = json.loads((run / "train_log.jsonl").read_text().splitlines()[0])
    assert "70 BatchNorm layers unfolded" in start["weights"]
    spec = tiny / "dataset.yaml"
    spec.write_text(spec.read_text().replace("name: wedge", "name: cone"))
    with pytest.raises(DetservoError, match=r"model classes .* pass --train"):
        train(tiny, recipe(weights=str(path), epochs=1), tmp_path / "s", max_steps_per_epoch=1)
    with pytest.raises(DetservoError, match="anchor_scales"):
        card_file = path.with_suffix(".json")
        card = json.loads(card_file.read_text())
        card.setdefault("provenance", {})["recipe"] = {"anchor_scales": [0.03, 0.5]}
        card_file.write_text(json.dumps(card))
        train(
            tiny,
            recipe(weights=str(path), epochs=1),
            tmp_path / "t",
            explicit_train=True,
            max_steps_per_epoch=1,
        )
