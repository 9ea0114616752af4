"""A run that fails part-way leaves a folder that --resume continues: a checkpoint write
that fails (a full disk) leaves last.pt at the epoch before and the logs free of
duplicates, an epoch left unvalidated is validated when it turns out to be the last, a
failed allocation is one line and leaves no run folder, and --max-steps is part of the run."""

import csv
import json
from pathlib import Path

import pytest
import torch
import torchvision

from detservo.errors import DetservoError
from detservo.training import loop
from detservo.training.checkpoint import load_checkpoint
from tests.training.test_run_semantics import recipe_file, run_cli

ALLOCATION_FAILED = (
    "[enforce fail at alloc_cpu.cpp:117] data. DefaultCPUAllocator: can't allocate memory: "
    "you tried to allocate 12000000000000 bytes. Error code 12 (Cannot allocate memory)"
)


@pytest.fixture(autouse=True)
def _no_plots(monkeypatch):
    """The curves and sample pictures are not what these tests check (and take seconds)."""
    monkeypatch.setattr(loop, "plot_curves", lambda *args, **kwargs: None)
    monkeypatch.setattr(loop, "plot_samples", lambda *args, **kwargs: None)


def rising_map(self, row):
    """A validation whose mAP@0.5 grows with the epoch: every epoch improves on the last."""
    row.update(map50=row["epoch"] / 10, map75=0.0, coco_map50=0.0, coco_map=0.0)
    return []


def metric_epochs(run):
    with open(run / "metrics.csv", newline="") as f:
        return [int(row["epoch"]) for row in csv.DictReader(f)]


def logged_epochs(run):
    lines = (run / "train_log.jsonl").read_text().splitlines()
    return [r["epoch"] for r in map(json.loads, lines) if r["event"] == "epoch"]


def epoch_of(path):
    return load_checkpoint(path)["epoch"]


@pytest.mark.parametrize("failing", ["best.pt", "last.pt"])
def test_a_checkpoint_that_cannot_be_written_leaves_last_pt_at_the_epoch_before(
    tiny, tmp_path, cli, monkeypatch, failing
):
    """Epoch 2's best.pt (or last.pt) write fails: last.pt still holds epoch 1, and the
    resumed run trains epoch 2 again, ends with both checkpoints at epoch 2 and logs
    epochs 1 and 2 once each."""
    recipe, run = recipe_file(tmp_path, epochs=2), tmp_path / "run"
    weights = run / "weights"
    monkeypatch.setattr(loop.Trainer, "validate", rising_map)
    real_save = loop.save_checkpoint

    def save(path, state):
        if Path(path).name == failing and state["epoch"] == 2:
            raise DetservoError("cannot be written (No space left on device)", where=path)
        real_save(path, state)

    with monkeypatch.context() as patch:
        patch.setattr(loop, "save_checkpoint", save)
        r = run_cli(cli, tiny, recipe, run)
    assert r.code == 1
    assert r.error_lines == [
        f"error: {weights / failing}: cannot be written (No space left on device)"
    ]
    assert epoch_of(weights / "last.pt") == 1
    r = run_cli(cli, tiny, recipe, run, "--resume")
    assert r.code == 0, r.err
    assert r.out.strip() == f"best val mAP@0.5 0.2000 (epoch 2, weights/best.pt); run folder {run}"
    assert epoch_of(weights / "last.pt") == epoch_of(weights / "best.pt") == 2
    assert metric_epochs(run) == logged_epochs(run) == [1, 2]
    if failing == "last.pt":  # epoch 2's rows were written before its last.pt failed
        assert f"note: the logs' rows of epoch 2 were dropped: {weights / 'last.pt'}" in r.err


def test_the_last_epoch_is_validated_when_it_was_not(tiny, tmp_path, cli, monkeypatch):
    """Planned for 3 epochs validated every 3rd, stopped in epoch 3, resumed with
    --epochs 2: epoch 2 is validated as a last epoch is, and best.pt written."""
    recipe, run = recipe_file(tmp_path, epochs=3, val_every=3), tmp_path / "run"
    real_step = loop.Trainer._step

    def step(self, images, targets, lr):
        if self.epoch == 2:
            raise KeyboardInterrupt
        return real_step(self, images, targets, lr)

    with monkeypatch.context() as patch:
        patch.setattr(loop.Trainer, "_step", step)
        assert run_cli(cli, tiny, recipe, run).code == 130
    weights = run / "weights"
    assert epoch_of(weights / "last.pt") == 2 and not (weights / "best.pt").exists()
    before = load_checkpoint(weights / "last.pt")
    r = run_cli(cli, tiny, recipe, run, "--resume", "--epochs", 2)
    assert r.code == 0, r.err
    assert (
        "note: the run has trained 2 of 2 epochs; epoch 2 was not validated (val_every 3): "
        "validating it as the last epoch"
    ) in r.err
    best = load_checkpoint(weights / "best.pt")
    assert best["epoch"] == best["best_epoch"] == 2 and best["step"] == before["step"]
    row = best["history"][-1]
    assert "map50" in row and row["loss"] == before["history"][-1]["loss"]
    assert r.out.strip() == (
        f"best val mAP@0.5 {row['map50']:.4f} (epoch 2, weights/best.pt); run folder {run}"
    )
    assert metric_epochs(run) == logged_epochs(run) == [1, 2]
    # validated once: the same command again has nothing left to do
    r = run_cli(cli, tiny, recipe, run, "--resume", "--epochs", 2)
    assert r.code == 0 and "nothing left to do" in r.err and "validating" not in r.err
    assert r.out.strip().startswith("best val mAP@0.5 ")
    assert metric_epochs(run) == [1, 2]


def test_a_run_without_a_validated_epoch_does_not_say_none_was_trained(tmp_path):
    result = loop.TrainResult(tmp_path, None, [{"epoch": 1, "loss": 1.0}], None)
    assert result.summary() == (
        f"no epoch validated: weights/last.pt holds epoch 1, no weights/best.pt; "
        f"run folder {tmp_path}"
    )


@pytest.fixture
def allocation_fails(monkeypatch):
    """The detector's forward fails as torch's CPU allocator does on a huge batch."""

    def forward(self, *args, **kwargs):
        raise RuntimeError(ALLOCATION_FAILED)

    monkeypatch.setattr(torchvision.models.detection.ssd.SSD, "forward", forward)


def test_a_failed_allocation_is_one_line_and_leaves_no_run_folder(
    tiny, tmp_path, cli, allocation_fails
):
    recipe, run = recipe_file(tmp_path, batch_size=2, input_size=320), tmp_path / "run"
    r = run_cli(cli, tiny, recipe, run)
    assert r.code == 1 and "Traceback" not in r.err
    assert r.error_lines == [
        "error: out of memory in epoch 1's training at batch_size 2 and input_size 320: lower "
        f"batch_size (--batch-size 1) or input_size in the recipe; nothing saved, {run} removed"
    ]
    assert not run.exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    r = run_cli(cli, tiny, recipe, empty)
    assert r.error_lines[0].endswith(f"nothing saved, the run's files removed from {empty}")
    assert list(empty.iterdir()) == []
    r = run_cli(cli, tiny, recipe_file(tmp_path, batch_size=1, input_size=320), run)
    assert r.error_lines[0].startswith(
        "error: out of memory in epoch 1's training at batch_size 1 and input_size 320: lower "
        "input_size in the recipe; "
    )


def test_a_failed_allocation_on_resume_leaves_the_run_as_it_was(tiny, tmp_path, cli, monkeypatch):
    """CUDA's out of memory (torch.OutOfMemoryError) in a resumed run: one line, the
    checkpoints and the metrics as they were."""
    recipe, run = recipe_file(tmp_path), tmp_path / "run"
    assert run_cli(cli, tiny, recipe, run).code == 0
    kept = [run / "weights" / "last.pt", run / "weights" / "best.pt", run / "metrics.csv"]
    before = [path.read_bytes() for path in kept]

    def forward(self, *args, **kwargs):
        raise torch.OutOfMemoryError("CUDA out of memory. Tried to allocate 11.18 TiB")

    monkeypatch.setattr(torchvision.models.detection.ssd.SSD, "forward", forward)
    r = run_cli(cli, tiny, recipe, run, "--resume", "--epochs", 2)
    assert r.code == 1 and "Traceback" not in r.err
    assert r.error_lines == [
        "error: out of GPU memory in epoch 2's training at batch_size 2 and input_size 320: "
        "lower batch_size (--batch-size 1) or input_size in the recipe"
    ]
    assert [path.read_bytes() for path in kept] == before


def test_max_steps_is_part_of_the_run(tiny, tmp_path, cli):
    """Started with --max-steps 1: a resume without it keeps one step an epoch (the 6
    training images make 3 batches of 2); another value is refused."""
    recipe, run = recipe_file(tmp_path), tmp_path / "run"
    assert run_cli(cli, tiny, recipe, run).code == 0
    args = ["train", "--data", tiny, "--out", run, "--resume", "--epochs", 2]
    r = cli(*args, "--max-steps", 2)
    assert r.error_lines == [
        f"error: {run}: --resume continues the run under its saved recipe: --max-steps 2 "
        "differs from the run's 1 (the step count and the learning-rate schedule were made "
        "with it); start a new run in another --out to change it"
    ]
    r = cli(*args)
    assert r.code == 0, r.err
    last = load_checkpoint(run / "weights" / "last.pt")
    assert last["epoch"] == 2 and last["step"] == 2 and last["max_steps_per_epoch"] == 1
