"""The shipped exports as training weights: the accurate tier's FCOS export
(export/fcos-rcll.onnx, a fixed 640 x 480 points-raw graph) starts a run on data of
any frame size, and a recipe of another model says what is wrong."""

from pathlib import Path

import pytest

from detservo.datasets.canonical import load
from detservo.datasets.importer import import_dataset
from detservo.datasets.toy import write_toy_darknet
from detservo.errors import DetservoError
from detservo.training.fcos_mobilenet import NAME
from detservo.training.init_weights import init_weights
from detservo.training.recipe import load_recipe
from detservo.training.registry import build_model

REPO = Path(__file__).resolve().parents[2]
FCOS_EXPORT = REPO / "export" / "fcos-rcll.onnx"


@pytest.fixture(scope="module")
def portrait(tmp_path_factory):
    """6 training images of 96 x 128 (width x height): portrait, as a phone holds it."""
    root = tmp_path_factory.mktemp("portrait")
    obj = write_toy_darknet(root / "src", n=8, seed=7, size=(96, 128), val_fraction=0.25)
    import_dataset(obj, "darknet", root / "ds", workers=1)
    return load(root / "ds")


@pytest.mark.slow
def test_the_fcos_export_starts_a_run_on_portrait_frames(portrait):
    """training/accurate.yaml --weights export/fcos-rcll.onnx --train all: the rebuilt
    model is held to the graph on the frames at the graph's own 640 x 480."""
    assert {r["width"] for r in portrait["train"].images} == {96}
    recipe = load_recipe(REPO / "training" / "accurate.yaml").replace(weights=str(FCOS_EXPORT))
    model = build_model(NAME, len(portrait.class_names), recipe.input_size)
    note = init_weights(model, recipe, portrait, explicit_train=True)
    assert "BatchNorm layers unfolded" in note, note
    assert "unfolded on 6 images" in note, note


def test_an_fcos_export_under_an_ssdlite_recipe_is_refused_for_what_it_is(portrait):
    recipe = load_recipe(REPO / "training" / "finetune.yaml").replace(weights=str(FCOS_EXPORT))
    model = build_model(recipe.model, len(portrait.class_names), recipe.input_size)
    with pytest.raises(DetservoError) as refused:
        init_weights(model, recipe, portrait, explicit_train=True)
    assert str(refused.value) == (
        f"{FCOS_EXPORT}: the export is a {NAME}, the recipe trains a "
        f"ssdlite320_mobilenet_v3_large: a {NAME} export trains only as a {NAME} (a recipe "
        f"with model: {NAME})"
    )
    assert "R-CNN" not in str(refused.value)


def test_train_help_names_the_exports_that_can_be_weights(cli):
    r = cli("train", "--help")
    text = " ".join(r.out.split())
    assert "FCOS" in text and "SSDlite" in text and "torchvision-full" in text
