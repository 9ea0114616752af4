"""A random-initialised SSDlite checkpoint (quality is irrelevant to parity and contracts),
a small canonical dataset of 160 x 120 toy images, and the checkpoint exported once.

The model fixtures need the training stack: on a robot-only install (no torch) the tests
that ask for them are skipped, and the rest of the suite still collects."""

import shutil

import pytest

from detservo.datasets.importer import import_dataset
from detservo.datasets.toy import TOY_CLASSES, write_toy_darknet

SSD = "ssdlite320_mobilenet_v3_large"
SIZES = {"disc": (0.04, 0.025), "block": (0.03, 0.02), "wedge": (0.0585, 0.02)}


@pytest.fixture(scope="session")
def toy_ds(tmp_path_factory):
    root = tmp_path_factory.mktemp("export-ds")
    obj = write_toy_darknet(root / "src", n=8, seed=11, size=(160, 120), val_fraction=0.5)
    import_dataset(obj, "darknet", root / "ds", workers=1)
    return root / "ds"


def save_toy_checkpoint(path, model, model_name, input_size, toy_ds):
    """Save ``model`` as a training checkpoint of the toy dataset (its classes given the
    object sizes in SIZES), as ``detservo train`` writes one; returns ``path``."""
    from detservo.datasets.canonical import load
    from detservo.training.checkpoint import annotations_hash, save_checkpoint

    ds = load(toy_ds)
    spec = ds.spec.to_dict()
    for c in spec["classes"]:
        c["width"], c["height"] = SIZES[c["name"]]
    save_checkpoint(
        path,
        {
            "model": model.state_dict(),
            "model_name": model_name,
            "num_classes": len(TOY_CLASSES),
            "input_size": input_size,
            "epoch": 0,
            "best_map": 0.0,
            "history": [],
            "recipe": {"val_score_threshold": 0.001, "max_detections": 100},
            "spec": spec,
            "annotations_hash": annotations_hash(ds["train"].to_coco()),
        },
    )
    return path


@pytest.fixture(scope="session")
def ssd_checkpoint(tmp_path_factory, toy_ds):
    torch = pytest.importorskip("torch")
    from detservo.training.registry import build_model

    torch.manual_seed(0)
    model = build_model(SSD, len(TOY_CLASSES), 320)
    with torch.no_grad():  # untrained, torchvision's init gives near-constant scores (ties)
        for mod in model.modules():
            if isinstance(mod, torch.nn.BatchNorm2d):
                mod.running_var.uniform_(0.5, 2.0)
                mod.running_mean.normal_(0, 0.1)
                mod.bias.normal_(0, 0.2)
        for q in model.head.parameters():
            q.add_(torch.randn_like(q) * 0.05)
    path = tmp_path_factory.mktemp("ckpt") / "weights" / "best.pt"
    return save_toy_checkpoint(path, model, SSD, 320, toy_ds)


@pytest.fixture(scope="session")
def _exported(tmp_path_factory, ssd_checkpoint, toy_ds):
    from detservo.export.onnx_export import export_checkpoint

    out = tmp_path_factory.mktemp("export") / "fast.onnx"
    samples = out.parent / "samples"
    samples.mkdir()
    for p in sorted((toy_ds / "images").rglob("*.*"))[:3]:
        shutil.copy(p, samples / p.name)
    card = export_checkpoint(ssd_checkpoint, out, samples=samples)
    return out, card


@pytest.fixture
def exported(_exported, tmp_path):
    """A private copy of the exported model and its card: (onnx path, card dict)."""
    src, card = _exported
    dst = tmp_path / "m" / src.name
    dst.parent.mkdir()
    shutil.copy(src, dst)
    shutil.copy(src.with_suffix(".json"), dst.with_suffix(".json"))
    return dst, card
