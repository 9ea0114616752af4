"""Fine-tuning: freezing, head adaptation, checkpoints (safe loading, resume), bad input."""

import json
import pickle
import urllib.error
from pathlib import Path

import pytest
import torch

from detservo.errors import DetservoError
from detservo.training.checkpoint import load_checkpoint, save_checkpoint
from detservo.training.freeze import apply_freeze, parts, train_mode
from detservo.training.loop import train
from detservo.training.recipe import TrainRecipe, load_recipe
from detservo.training.registry import (
    adapt_state_dict,
    available_models,
    build_model,
    coco_state_dict,
)

SSD = "ssdlite320_mobilenet_v3_large"
RECIPES = Path(__file__).resolve().parents[2] / "training"


TINY_RECIPE = dict(
    model=SSD,
    weights="none",
    epochs=2,
    batch_size=2,
    workers=0,
    precision="fp32",
    schedule={"warmup_iters": 1},
    channels_last=False,
    sample_images=2,
)
"""A small, quick CPU recipe for the ``tiny`` data (as a dict: also written as YAML)."""


def recipe(**kw):
    from detservo.config import from_dict

    return from_dict(TrainRecipe, {**TINY_RECIPE, **kw})


def fine_tune_from(tiny, run, out, explicit_train=False, **kw):
    """One step of training from ``run``'s last checkpoint into ``out``."""
    return train(
        tiny,
        recipe(weights=str(run / "weights" / "last.pt"), epochs=1, **kw),
        out,
        explicit_train=explicit_train,
        max_steps_per_epoch=1,
    )


def test_head_training_freezes_backbone_and_its_batchnorm():
    torch.manual_seed(0)
    model = build_model(SSD, 3, 320)
    frozen = apply_freeze(model, "head")
    p = parts(model)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    train_mode(model, frozen)
    opt = torch.optim.SGD([q for q in model.parameters() if q.requires_grad], lr=0.05)
    images = [torch.rand(3, 96, 128) for _ in range(2)]
    targets = [{"boxes": torch.tensor([[10.0, 10.0, 60.0, 50.0]]), "labels": torch.tensor([1])}] * 2
    loss = sum(model(images, targets).values())
    loss.backward()
    opt.step()
    after = model.state_dict()
    backbone_keys = [k for k in after if k.startswith("backbone.")]
    head_keys = [k for k in after if k.startswith("head.")]
    assert all(
        torch.equal(before[k], after[k]) for k in backbone_keys
    )  # weights and BN running stats
    assert any(not torch.equal(before[k], after[k]) for k in head_keys)
    assert all(
        not m.training for m in p["backbone"][0].modules() if isinstance(m, torch.nn.BatchNorm2d)
    )


def test_frozen_batchnorm_keeps_running_statistics_and_trains_the_rest(tiny, tmp_path):
    def stats(model):
        return {k: v.clone() for k, v in model.state_dict().items() if "running_" in k}

    start = stats(build_model(SSD, 3, 320))  # mean 0, variance 1 at initialisation
    frozen = train(
        tiny, recipe(epochs=1, batchnorm="frozen"), tmp_path / "f", max_steps_per_epoch=2
    ).model.state_dict()
    assert all(torch.equal(start[k], frozen[k]) for k in start)
    scale = "backbone.features.0.0.1.weight"  # the first BatchNorm's affine scale, 1 at start
    assert not torch.equal(frozen[scale], torch.ones_like(frozen[scale]))
    trained = train(tiny, recipe(epochs=1), tmp_path / "t", max_steps_per_epoch=2).model
    assert any(not torch.equal(start[k], v) for k, v in stats(trained).items())


def test_adapt_head_from_other_class_count(tmp_path):
    torch.manual_seed(1)
    donor = build_model(SSD, 5, 320)
    path = tmp_path / "donor.pt"
    torch.save(donor.state_dict(), path)  # a plain torchvision state dict
    model = build_model(SSD, 2, 320)
    copied, kept = adapt_state_dict(model, load_checkpoint(path))
    assert kept and all(k.startswith("head.classification_head") for k in kept)
    assert all(torch.equal(model.state_dict()[k], donor.state_dict()[k]) for k in copied)
    assert any(k.startswith("backbone.") for k in copied)


def test_coco_weights_offline_names_file_and_place(monkeypatch, tmp_path):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))

    def offline(*args, **kwargs):
        raise urllib.error.URLError("no network")

    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", offline)
    with pytest.raises(DetservoError) as info:
        coco_state_dict(SSD)
    msg = str(info.value)
    assert "https://download.pytorch.org/models/ssdlite320_mobilenet_v3_large_coco" in msg
    assert str(tmp_path / "hub" / "checkpoints" / "ssdlite320_mobilenet_v3_large_coco") in msg
    assert "\n" not in msg


class Exploit:
    def __reduce__(self):
        import os

        return (os.system, ("echo pwned > /dev/null",))


def test_crafted_checkpoint_is_refused(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"model": Exploit()}, path)
    with pytest.raises(DetservoError, match="refused: not a plain-data checkpoint"):
        load_checkpoint(path)
    path.write_bytes(pickle.dumps({"x": Exploit()}))
    with pytest.raises(DetservoError):
        load_checkpoint(path)


def test_checkpoint_round_trip(tmp_path):
    state = {
        "model": {"w": torch.ones(2)},
        "model_name": "ssdlite320_mobilenet_v3_large",
        "num_classes": 1,
        "input_size": 320,
        "spec": {"classes": [{"name": "disc"}]},
        "epoch": 3,
        "rng": {"python": (3, (1, 2), None)},
        "recipe": {"a": [1, 2]},
    }
    save_checkpoint(tmp_path / "c.pt", state)
    loaded = load_checkpoint(tmp_path / "c.pt")
    assert loaded["epoch"] == 3 and torch.equal(loaded["model"]["w"], torch.ones(2))


@pytest.mark.slow
def test_train_writes_run_folder_and_resume_is_exact(tiny, tmp_path):
    straight = train(tiny, recipe(epochs=2), tmp_path / "straight", max_steps_per_epoch=2)
    run = tmp_path / "resumed"
    train(tiny, recipe(epochs=1), run, max_steps_per_epoch=2)
    # continued under its saved recipe, extended to 2 epochs: from the resumed step on the
    # learning rate is that of a 2-epoch run (the first epoch's rates coincide here: a
    # 1-step warm-up, then the peak)
    resumed = train(tiny, recipe(epochs=2), run, resume=True, max_steps_per_epoch=2)
    a, b = straight.model.state_dict(), resumed.model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    for name in (
        "config.yaml",
        "metrics.csv",
        "train_log.jsonl",
        "curves.png",
        "samples.png",
        "weights/best.pt",
    ):
        assert (run / name).exists(), name
    rows = (run / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("epoch,step,loss") and len(rows) == 3
    events = [
        json.loads(line)["event"] for line in (run / "train_log.jsonl").read_text().splitlines()
    ]
    assert events.count("epoch") == 2 and events.count("start") == 2


def test_resume_on_other_data_is_refused(tiny, tmp_path):
    run = tmp_path / "r"
    train(tiny, recipe(epochs=1), run, max_steps_per_epoch=1)
    ann = tiny / "annotations" / "train.json"
    data = json.loads(ann.read_text())
    data["annotations"] = data["annotations"][1:]
    ann.write_text(json.dumps(data))
    with pytest.raises(DetservoError, match="annotation hash mismatch"):
        train(tiny, recipe(epochs=2), run, resume=True)


def test_bad_training_inputs(tiny, tmp_path, cli):
    (tmp_path / "bad.yaml").write_text(f"model: {SSD}\nepoch: 3\n")
    r = cli("train", "--data", tiny, "--recipe", tmp_path / "bad.yaml")
    assert r.code == 1 and "unknown key 'epoch'" in r.err and "bad.yaml" in r.err
    (tmp_path / "copied.yaml").write_text(f"model: {SSD}\naugment: augment-missing.yaml\n")
    r = cli("train", "--data", tiny, "--recipe", tmp_path / "copied.yaml")
    assert r.code == 1 and "augment-missing.yaml is neither beside the recipe" in r.err
    assert "copied.yaml" in r.err
    ann = tiny / "annotations" / "train.json"
    data = json.loads(ann.read_text())
    data["images"][0]["width"] = 20
    ann.write_text(json.dumps(data))
    with pytest.raises(DetservoError, match="smaller than the 32 px minimum"):
        train(tiny, recipe(), tmp_path / "x")
    data["images"], data["annotations"] = [], []
    ann.write_text(json.dumps(data))
    with pytest.raises(DetservoError, match="no images to train on"):
        train(tiny, recipe(), tmp_path / "y")


def test_checkpoint_with_other_classes_needs_explicit_train(tiny, tmp_path):
    run = tmp_path / "r"
    train(tiny, recipe(epochs=1), run, max_steps_per_epoch=1)
    spec = tiny / "dataset.yaml"
    spec.write_text(spec.read_text().replace("name: wedge", "name: cone"))
    with pytest.raises(DetservoError, match="pass --train"):
        fine_tune_from(tiny, run, tmp_path / "s")
    result = fine_tune_from(tiny, run, tmp_path / "t", train="head", explicit_train=True)
    assert result.history


def test_a_recipe_for_other_classes_trains_a_new_class_head(tiny, tmp_path):
    from detservo.datasets import load
    from detservo.training.checkpoint import model_state
    from detservo.training.init_weights import init_weights

    run = tmp_path / "r"
    train(tiny, recipe(epochs=1), run, max_steps_per_epoch=1)
    spec = tiny / "dataset.yaml"
    spec.write_text(spec.read_text().replace("name: wedge", "name: cone"))
    ckpt = run / "weights" / "last.pt"
    r = recipe(weights=str(ckpt), other_classes="new_head")
    model = build_model(r.model, len(load(tiny).class_names), r.input_size, r.anchor_scales)
    fresh = {k: v.clone() for k, v in model.state_dict().items()}
    init_weights(model, r, load(tiny), explicit_train=False)
    theirs, ours = model_state(load_checkpoint(ckpt)), model.state_dict()
    scores = [k for k in ours if "classification_head" in k]
    boxes = [k for k in ours if "regression_head" in k]
    assert scores and boxes
    # same class count, other names: the scores start afresh, the boxes and features are kept
    assert all(torch.equal(ours[k], fresh[k]) for k in scores)
    assert not any(torch.equal(ours[k], fresh[k]) for k in boxes if fresh[k].dim() > 1)
    assert all(torch.equal(ours[k], theirs[k]) for k in boxes)
    assert torch.equal(
        ours["backbone.features.0.0.0.weight"], theirs["backbone.features.0.0.0.weight"]
    )
    assert fine_tune_from(tiny, run, tmp_path / "t", other_classes="new_head").history


def _anchor_sides(model, size=320):
    from torchvision.models.detection.image_list import ImageList

    x = torch.zeros(1, 3, size, size)
    model.eval()
    with torch.no_grad():
        feats = list(model.backbone(x).values())
    a = model.anchor_generator(ImageList(x, [(size, size)]), feats)[0]
    return ((a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])).sqrt()


def test_anchor_scales_set_the_default_box_sizes_and_keep_the_head():
    default = build_model(SSD, 3, 320)
    small = build_model(SSD, 3, 320, anchor_scales=(0.03, 0.5))
    # square anchors of level 0 are s_min * 320 (clipped boxes aside): 0.2 -> 64 px, 0.03 -> 9.6 px
    assert _anchor_sides(default).min().item() == pytest.approx(64.0, abs=1e-3)
    assert _anchor_sides(small).min().item() == pytest.approx(9.6, abs=1e-3)
    assert {k: v.shape for k, v in default.state_dict().items()} == {
        k: v.shape for k, v in small.state_dict().items()
    }
    with pytest.raises(DetservoError, match="SSD models only"):
        build_model("fasterrcnn_mobilenet_v3_large_fpn", 3, 320, anchor_scales=(0.03, 0.5))
    with pytest.raises(DetservoError, match="0 < min < max"):
        build_model(SSD, 3, 320, anchor_scales=(0.5, 0.1))


def test_ssdlite_at_another_square_input():
    """SSDlite at 512 x 512: the transform stretches to 512, the feature maps are 32, 16,
    8, 4, 2, 1 cells (6 default boxes each: 8190), the smallest default box is
    0.03 * 512 px, and the weights keep the 320 model's shapes (so they load)."""
    at_320 = build_model(SSD, 3, 320, anchor_scales=(0.03, 0.5))
    at_512 = build_model(SSD, 3, 512, anchor_scales=(0.03, 0.5))
    assert at_512.transform.fixed_size == (512, 512)
    sides = _anchor_sides(at_512, 512)
    assert len(sides) == 6 * (32**2 + 16**2 + 8**2 + 4**2 + 2**2 + 1)
    assert len(_anchor_sides(at_320)) == 6 * (20**2 + 10**2 + 5**2 + 3**2 + 2**2 + 1)
    assert sides.min().item() == pytest.approx(0.03 * 512, abs=1e-3)
    at_512.load_state_dict(at_320.state_dict())
    frame = torch.rand(3, 480, 640)
    with torch.no_grad():
        images, _ = at_512.transform([frame])
    assert tuple(images.tensors.shape[-2:]) == (512, 512)
    with pytest.raises(DetservoError, match="input_size >= 64"):
        build_model(SSD, 3, 32)


def test_anchor_scales_travel_with_the_checkpoint(tiny, tmp_path):
    from detservo.export.torch_model import load_torch_model

    run = tmp_path / "r"
    train(tiny, recipe(epochs=1, anchor_scales=[0.05, 0.6]), run, max_steps_per_epoch=1)
    model, _ = load_torch_model(run / "weights" / "last.pt")
    assert _anchor_sides(model).min().item() == pytest.approx(16.0, abs=1e-3)
    with pytest.raises(DetservoError, match="anchor_scales"):
        fine_tune_from(tiny, run, tmp_path / "s")


@pytest.mark.parametrize(
    "path",
    sorted(p for p in RECIPES.glob("*.yaml") if not p.name.startswith("augment-"))
    + sorted((RECIPES.parent / "studies" / "configs" / "finetune-arms").glob("*.yaml"))
    + sorted(
        p
        for p in (RECIPES.parent / "studies" / "configs" / "design-arms").glob("*.yaml")
        if not p.name.startswith("augment-")
    )
    + sorted((RECIPES.parent / "studies" / "configs" / "scratch").glob("*.yaml")),
    ids=lambda p: p.name,
)
def test_shipped_training_recipes_load(path):
    """Every model recipe under training/ and every fine-tuning, design and learning-speed
    arm of docs/TRAINING.md parses with strict keys, names a registered model and finds its augmentation recipe
    (the commands in the docs run them)."""
    r = load_recipe(path)
    assert r.model in available_models()
    assert Path(r.augment).exists()
