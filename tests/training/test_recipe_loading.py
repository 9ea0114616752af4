"""Reading a recipe: the default that ships with the package (found from any folder),
numbers as the user wrote them, and every refusal naming the file and the key."""

from pathlib import Path

import pytest
import yaml

from detservo.config import to_dict
from detservo.errors import ConfigError
from detservo.training.checkpoint import load_checkpoint
from detservo.training.recipe import DEFAULT_RECIPE, load_recipe
from tests.training.test_run_semantics import BASE

REPO = Path(__file__).resolve().parents[2]


def test_train_without_a_recipe_runs_from_outside_the_checkout(tiny, tmp_path, monkeypatch, cli):
    """The newcomer's command, in a folder that has no training/ beside it."""
    work = tmp_path / "elsewhere"
    work.mkdir()
    monkeypatch.chdir(work)
    args = ["train", "--data", tiny, "--model", "ssdlite320_mobilenet_v3_large"]
    args += ["--weights", "none", "--epochs", 1, "--out", "R", "--max-steps", 1]
    r = cli(*args)
    assert r.code == 0, r.err
    saved = load_checkpoint(work / "R" / "weights" / "last.pt")["recipe"]
    shipped = to_dict(load_recipe(REPO / "training" / "fast.yaml").replace(epochs=1))
    assert {**saved, "augment": None} == {**shipped, "augment": None}
    assert (
        Path(saved["augment"]).read_bytes() == (REPO / "training/augment-synth.yaml").read_bytes()
    )


@pytest.mark.parametrize("name", ["fast.yaml", "augment-synth.yaml"])
def test_the_shipped_default_recipe_is_the_repository_s(name):
    """One recipe under two paths: edit training/NAME, then copy it to the package."""
    packaged = DEFAULT_RECIPE.parent / name
    assert packaged.read_bytes() == (REPO / "training" / name).read_bytes(), (
        f"copy training/{name} to {packaged.relative_to(REPO)}"
    )


def recipe_text(tmp_path, text):
    path = tmp_path / "r.yaml"
    path.write_text(yaml.safe_dump(BASE) + text)
    return path


def test_a_number_in_exponent_form_is_a_number(tmp_path):
    recipe = load_recipe(recipe_text(tmp_path, "optimizer: {name: adamw, lr: 3e-3}\n"))
    assert recipe.optimizer.lr == 0.003
    recipe = load_recipe(recipe_text(tmp_path, "optimizer: {weight_decay: 1E-4}\n"))
    assert recipe.optimizer.weight_decay == 1e-4
    with pytest.raises(ConfigError, match=r"key 'optimizer.lr': expected float, got str 'fast'"):
        load_recipe(recipe_text(tmp_path, "optimizer: {lr: fast}\n"))


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("input_size: 1000000\n", "input_size must be in [1, 4096], got 1000000"),
        ("batch_size: 5000\n", "batch_size must be in [1, 1024], got 5000"),
        ("optimizer: {lr: 100.0}\n", "key 'optimizer': lr must be in (0, 10.0], got 100.0"),
        (
            "schedule: {warmup_iters: 1000000000}\n",
            "key 'schedule': warmup_iters must be in [0, 10000000]",
        ),
        ("anchor_scales: [0.9, 0.1]\n", "anchor_scales must satisfy 0 < min < max <= 1, got"),
        ("model: resnet9000\n", "model 'resnet9000' is not a detection model detservo builds"),
        (
            "model: fasterrcnn_mobilenet_v3_large_fpn\nanchor_scales: [0.1, 0.9]\n",
            "anchor_scales applies to SSD models only, not fasterrcnn_mobilenet_v3_large_fpn",
        ),
    ],
    ids=["input", "batch", "lr", "warmup", "anchors", "model", "anchors-rcnn"],
)
def test_a_recipe_out_of_range_is_refused_naming_file_and_key(tmp_path, cli, tiny, text, problem):
    path = tmp_path / "r.yaml"
    path.write_text(yaml.safe_dump({k: v for k, v in BASE.items() if k != "model"}))
    if not text.startswith("model:"):
        text = f"model: {BASE['model']}\n{text}"
    path.write_text(path.read_text() + text)
    run = tmp_path / "run"
    r = cli("train", "--data", tiny, "--recipe", path, "--out", run)
    assert r.code == 1 and len(r.error_lines) == 1, r.err
    assert r.error_lines[0].startswith(f"error: {path}: {problem}")
    assert not run.exists()


def test_an_unknown_model_on_the_command_line_names_the_option(tmp_path, cli, tiny):
    run = tmp_path / "run"
    r = cli("train", "--data", tiny, "--model", "resnet9000", "--out", run)
    assert r.code == 1 and len(r.error_lines) == 1
    assert r.error_lines[0].startswith(
        "error: --model resnet9000: model 'resnet9000' is not a detection model"
    )
    assert not run.exists()
