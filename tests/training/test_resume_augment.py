"""A run's augmentation recipe is saved by its absolute path and compared on --resume
by what it does (its parsed values), not by the path string: the run resumes from any
working folder, under any path to the same file, and an edited file is refused."""

import shutil
from pathlib import Path

import pytest
import yaml

from detservo.training import loop
from detservo.training.checkpoint import load_checkpoint
from tests.training.test_run_semantics import BASE

REPO = Path(__file__).resolve().parents[2]
AUGMENT = REPO / "training" / "augment-synth.yaml"


@pytest.fixture(autouse=True)
def _no_plots(monkeypatch):
    monkeypatch.setattr(loop, "plot_curves", lambda *args, **kwargs: None)
    monkeypatch.setattr(loop, "plot_samples", lambda *args, **kwargs: None)


@pytest.fixture
def recipes(tmp_path):
    """``tmp_path/a/recipes/r.yaml`` (BASE with ``augment: aug.yaml``) and its aug.yaml."""
    folder = tmp_path / "a" / "recipes"
    folder.mkdir(parents=True)
    shutil.copy(AUGMENT, folder / "aug.yaml")
    (folder / "r.yaml").write_text(yaml.safe_dump({**BASE, "augment": "aug.yaml"}))
    return folder


def train(cli, tiny, out, *extra):
    return cli("train", "--data", tiny, "--out", out, "--max-steps", 1, *extra)


def saved_augment(run):
    return load_checkpoint(run / "weights" / "last.pt")["recipe"]["augment"]


def test_a_run_resumes_from_another_working_folder(tiny, tmp_path, recipes, cli, monkeypatch):
    """Started with a relative --recipe in a/; resumed in b/, where a file of the same
    relative path holds another augmentation: the run's own file is read."""
    run = tmp_path / "run"
    monkeypatch.chdir(tmp_path / "a")
    assert train(cli, tiny, run, "--recipe", "recipes/r.yaml").code == 0
    assert saved_augment(run) == str(recipes / "aug.yaml")
    other = tmp_path / "b" / "recipes"
    other.mkdir(parents=True)
    (other / "aug.yaml").write_text("rotate90:\n  quarter_turns: [1]\n  p: 1.0\n")
    monkeypatch.chdir(tmp_path / "b")
    r = train(cli, tiny, run, "--resume", "--epochs", 2)
    assert r.code == 0, r.err
    assert saved_augment(run) == str(recipes / "aug.yaml")
    assert load_checkpoint(run / "weights" / "last.pt")["epoch"] == 2


def test_the_same_recipe_by_another_path_resumes(tiny, tmp_path, recipes, cli, monkeypatch):
    """recipes/r.yaml from a/, then ../a/recipes/r.yaml from b/: the same files."""
    run = tmp_path / "run"
    (tmp_path / "b").mkdir()
    monkeypatch.chdir(tmp_path / "a")
    assert train(cli, tiny, run, "--recipe", "recipes/r.yaml").code == 0
    monkeypatch.chdir(tmp_path / "b")
    r = train(cli, tiny, run, "--recipe", "../a/recipes/r.yaml", "--resume", "--epochs", 2)
    assert r.code == 0, r.err
    assert load_checkpoint(run / "weights" / "last.pt")["epoch"] == 2


def test_the_default_recipe_resumes_with_the_repository_s_copy(tiny, tmp_path, cli, monkeypatch):
    """Started without --recipe (the packaged fast.yaml), resumed with
    --recipe training/fast.yaml: the same recipe, its augment file in another folder."""
    run = tmp_path / "run"
    common = ["--weights", "none", "--batch-size", 2, "--workers", 0]
    assert train(cli, tiny, run, *common, "--epochs", 1).code == 0
    monkeypatch.chdir(REPO)
    r = train(cli, tiny, run, *common, "--recipe", "training/fast.yaml", "--resume", "--epochs", 2)
    assert r.code == 0, r.err
    assert load_checkpoint(run / "weights" / "last.pt")["epoch"] == 2


def test_an_edited_augment_file_is_a_changed_recipe(tiny, tmp_path, recipes, cli):
    """A comment added to the augment file changes nothing; a value changed is refused."""
    run, recipe, augment = tmp_path / "run", recipes / "r.yaml", recipes / "aug.yaml"
    assert train(cli, tiny, run, "--recipe", recipe).code == 0
    augment.write_text(augment.read_text() + "# a note, no value\n")
    r = train(cli, tiny, run, "--recipe", recipe, "--resume", "--epochs", 2)
    assert r.code == 0, r.err
    text = augment.read_text()
    assert "  p: 0.5 " in text
    augment.write_text(text.replace("  p: 0.5 ", "  p: 0.9 ", 1))
    before = (run / "weights" / "last.pt").read_bytes()
    for again in (["--recipe", recipe], []):
        r = train(cli, tiny, run, *again, "--resume", "--epochs", 3)
        assert r.error_lines == [
            f"error: {run}: --resume continues the run under its saved recipe: the "
            f"augmentation recipe {augment} gives another augmentation than the run started "
            "with (edited since, or another file: its values differ; the run so far was "
            "augmented by it); start a new run in another --out to change it"
        ]
    assert (run / "weights" / "last.pt").read_bytes() == before
    augment.unlink()
    r = train(cli, tiny, run, "--resume", "--epochs", 3)
    assert r.error_lines == [
        f"error: {run}: the run's augmentation recipe {augment} is not found; pass --recipe "
        "with a recipe whose augment file gives the same augmentation"
    ]
