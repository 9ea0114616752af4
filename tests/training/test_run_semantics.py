"""What a training run does with its folder, --resume and its options: interrupted
first epochs, epoch changes and refused changes on resume, out-of-range options, no val
split."""

import json
import math
import shutil

import pytest
import yaml

from detservo.errors import DetservoError
from detservo.training import loop
from detservo.training.checkpoint import load_checkpoint
from detservo.training.loop import train
from detservo.training.resume import recipe_from_checkpoint
from detservo.training.schedule import learning_rate
from tests.training.test_training import TINY_RECIPE

BASE = {**TINY_RECIPE, "epochs": 1, "bn_batches": 1}


def recipe_file(tmp_path, name="r.yaml", **kw):
    path = tmp_path / name
    path.write_text(yaml.safe_dump({**BASE, **kw}))
    return path


def run_cli(cli, tiny, recipe, out, *extra):
    return cli("train", "--data", tiny, "--recipe", recipe, "--out", out, "--max-steps", 1, *extra)


def events(run):
    return [
        json.loads(line)["event"] for line in (run / "train_log.jsonl").read_text().splitlines()
    ]


@pytest.fixture(scope="module", autouse=True)
def _no_plots():
    """The curves and sample pictures are not what these tests check (and take seconds)."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(loop, "plot_curves", lambda *args, **kwargs: None)
        patch.setattr(loop, "plot_samples", lambda *args, **kwargs: None)
        yield


@pytest.fixture(scope="module")
def _one_epoch_master(_tiny_master, tmp_path_factory):
    run = tmp_path_factory.mktemp("one-epoch") / "run"
    train(_tiny_master, recipe_from_checkpoint(BASE), run, max_steps_per_epoch=1)
    return run


@pytest.fixture
def one_epoch_run(_one_epoch_master, tmp_path):
    """A run folder of one finished epoch (BASE recipe) on the ``tiny`` data."""
    run = tmp_path / "run"
    shutil.copytree(_one_epoch_master, run)
    return run


def interrupt_first_step(monkeypatch):
    def stop(self, images, targets, lr):
        raise KeyboardInterrupt

    monkeypatch.setattr(loop.Trainer, "_step", stop)


def test_a_run_interrupted_in_its_first_epoch_starts_over(tiny, tmp_path, monkeypatch, cli):
    recipe, run = recipe_file(tmp_path), tmp_path / "run"
    with monkeypatch.context() as patch:
        interrupt_first_step(patch)
        r = run_cli(cli, tiny, recipe, run)
    assert r.code == 130
    assert r.err.strip().splitlines()[-1] == (
        "interrupted in epoch 1's training, before the run's first checkpoint: nothing saved; "
        f"start it over with: detservo train --data {tiny} --out {run} --recipe {recipe} "
        "--max-steps 1"
    )
    assert sorted(p.name for p in run.iterdir()) == ["config.yaml", "train_log.jsonl", "weights"]
    assert list((run / "weights").iterdir()) == []
    r = run_cli(cli, tiny, recipe, run, "--resume")
    assert r.code == 1
    assert r.error_lines == [
        f"error: {run / 'weights' / 'last.pt'}: no checkpoint to resume: the run was "
        "interrupted in epoch 1's training, before its first checkpoint; run the same command "
        "without --resume to start it over"
    ]
    r = run_cli(cli, tiny, recipe, run)
    assert r.code == 0, r.err
    assert f"note: {run}: an earlier run stopped before its first checkpoint" in r.err
    assert (run / "weights" / "last.pt").is_file()
    assert events(run) == ["start", "epoch", "end"]  # the dead start's log is gone
    # a folder with a checkpoint, or with files of its own, is not taken over
    r = run_cli(cli, tiny, recipe, run)
    assert r.code == 1 and "run folder exists (pass --resume" in r.err
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    r = run_cli(cli, tiny, recipe, mine)
    assert r.error_lines == [
        f"error: {mine}: --out holds files that are not a run's (notes.txt); choose a new or "
        "empty folder"
    ]
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]


def test_ctrl_c_in_the_first_validation_is_told_as_such(tiny, tmp_path, monkeypatch, cli):
    recipe, run = recipe_file(tmp_path), tmp_path / "run"

    def stop(self, row):
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(loop.Trainer, "validate", stop)
        r = run_cli(cli, tiny, recipe, run)
    assert r.code == 130
    assert (
        r.err.strip()
        .splitlines()[-1]
        .startswith(
            "interrupted in epoch 1's validation, before the run's first checkpoint: nothing saved"
        )
    )
    r = run_cli(cli, tiny, recipe, run, "--resume")
    assert r.error_lines == [
        f"error: {run / 'weights' / 'last.pt'}: no checkpoint to resume: the run was "
        "interrupted in epoch 1's validation, before its first checkpoint; run the same "
        "command without --resume to start it over"
    ]


def test_ctrl_c_after_a_checkpoint_says_where_the_run_stands(tiny, one_epoch_run, cli, monkeypatch):
    run = one_epoch_run
    with monkeypatch.context() as patch:
        interrupt_first_step(patch)
        r = cli("train", "--data", tiny, "--out", run, "--resume", "--epochs", 3, "--max-steps", 1)
    assert r.code == 130
    last = run / "weights" / "last.pt"
    assert r.err.strip().splitlines()[-1] == (
        f"interrupted in epoch 2's training; {last} holds epoch 1 of 3; resume with: "
        f"detservo train --data {tiny} --out {run} --epochs 3 --max-steps 1 --resume"
    )
    assert load_checkpoint(last)["epoch"] == 1


def test_ctrl_c_while_setting_up_leaves_the_run_as_it_was(tiny, one_epoch_run, cli, monkeypatch):
    run = one_epoch_run
    before = (run / "weights" / "last.pt").read_bytes()

    def stop(*args):
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(loop.resume, "set_rng_state", stop)
        r = cli("train", "--data", tiny, "--out", run, "--resume", "--epochs", 2)
    last = run / "weights" / "last.pt"
    assert r.code == 130
    assert r.err.strip().splitlines()[-1] == (
        f"interrupted while setting the run up; {last} holds epoch 1 of 1; resume with: "
        f"detservo train --data {tiny} --out {run} --epochs 2 --resume"
    )
    assert last.read_bytes() == before


def test_val_every_zero_is_refused_before_the_run_starts(tiny, tmp_path, cli):
    recipe, run = recipe_file(tmp_path, val_every=0), tmp_path / "run"
    r = run_cli(cli, tiny, recipe, run)
    assert r.error_lines == [f"error: {recipe}: val_every must be in [1, 100000], got 0"]
    assert not run.exists()


def test_resume_with_epochs_trains_on_to_them_on_the_new_schedule(tiny, one_epoch_run, cli):
    run = one_epoch_run
    r = cli("train", "--data", tiny, "--out", run, "--resume", "--epochs", 3, "--max-steps", 1)
    assert r.code == 0, r.err
    assert (
        "note: resuming after epoch 1: training to epoch 3 (planned: 1); the cosine learning "
        "rate now decays over 3 epochs from step 1 on"
    ) in r.err
    ckpt = load_checkpoint(run / "weights" / "last.pt")
    assert ckpt["epoch"] == 3 and ckpt["step"] == 3 and ckpt["recipe"]["epochs"] == 3
    rows = ckpt["history"]
    assert [row["epoch"] for row in rows] == [1, 2, 3]
    resumed = recipe_from_checkpoint(ckpt["recipe"])
    # the rates after the resume are those of a run planned for 3 epochs from the start
    for step, row in ((1, rows[1]), (2, rows[2])):
        lr = learning_rate(step, 3, 1, resumed.optimizer.lr, resumed.schedule)
        assert math.isclose(row["lr"], lr)
    assert rows[1]["lr"] > rows[2]["lr"]
    assert events(run).count("resume") == 1
    # fewer epochs than already trained: refused; a plain --resume of a finished run: nothing to do
    r = cli("train", "--data", tiny, "--out", run, "--resume", "--epochs", 2)
    assert r.error_lines == [
        f"error: {run}: --epochs 2: the run has already trained 3 epochs (ask for 3 or more)"
    ]
    r = cli("train", "--data", tiny, "--out", run, "--resume")
    assert r.code == 0 and r.out.startswith("best val mAP@0.5 ")
    assert events(run).count("epoch") == 3


@pytest.mark.parametrize(
    ("extra", "asked", "theirs", "reason"),
    [
        (
            ("--batch-size", 4),
            "--batch-size 4",
            "2",
            "the optimiser state, the data order and the step count were made at it",
        ),
        (
            ("--weights", "coco"),
            "--weights coco",
            "'none'",
            "a resumed run starts from its own last.pt, not from other weights",
        ),
        (
            ("--train", "head"),
            "--train head",
            "'all'",
            "the frozen layers and the optimiser's parameters were set up for it",
        ),
    ],
    ids=["batch-size", "weights", "train"],
)
def test_resume_refuses_other_command_line_changes(
    tiny, one_epoch_run, cli, extra, asked, theirs, reason
):
    run = one_epoch_run
    before = (run / "weights" / "last.pt").read_bytes()
    r = cli("train", "--data", tiny, "--out", run, "--resume", *extra)
    assert r.error_lines == [
        f"error: {run}: --resume continues the run under its saved recipe: {asked} differs "
        f"from the run's {theirs} ({reason}); start a new run in another --out to change it"
    ]
    assert (run / "weights" / "last.pt").read_bytes() == before
    assert events(run).count("start") == 1


def test_resume_refuses_a_recipe_with_other_values_and_other_data(
    tiny, tmp_path, one_epoch_run, cli
):
    run = one_epoch_run
    other = recipe_file(tmp_path, "other.yaml", optimizer={"lr": 0.5})
    r = cli("train", "--data", tiny, "--recipe", other, "--out", run, "--resume")
    assert len(r.error_lines) == 1
    assert r.error_lines[0].startswith(
        f"error: {run}: --resume continues the run under its saved recipe: optimizer "
    )
    assert "'lr': 0.5" in r.err and "(the optimiser state was made with it)" in r.err
    # the same recipe again, with a new epoch count in it, is an epoch change
    longer = recipe_file(tmp_path, "longer.yaml", epochs=2)
    r = cli("train", "--data", tiny, "--recipe", longer, "--out", run, "--resume", "--max-steps", 1)
    assert r.code == 0, r.err
    assert load_checkpoint(run / "weights" / "last.pt")["epoch"] == 2
    ann = tiny / "annotations" / "train.json"
    coco = json.loads(ann.read_text())
    coco["annotations"] = coco["annotations"][1:]
    ann.write_text(json.dumps(coco))
    r = cli("train", "--data", tiny, "--out", run, "--resume", "--epochs", 3)
    assert r.code == 1 and "annotation hash mismatch" in r.err


@pytest.mark.parametrize(
    ("extra", "line"),
    [
        (("--epochs", 0), "error: --epochs must be in [1, 100000], got 0"),
        (("--epochs", -1), "error: --epochs must be in [1, 100000], got -1"),
        (("--batch-size", 0), "error: --batch-size must be in [1, 1024], got 0"),
        (("--batch-size", 100000), "error: --batch-size must be in [1, 1024], got 100000"),
        (("--workers", -2), "error: --workers must be in [0, 256], got -2"),
        (("--max-steps", -1), "error: --max-steps must be in [1, 10000000], got -1"),
        (("--max-steps", 0), "error: --max-steps must be in [1, 10000000], got 0"),
    ],
    ids=[
        "epochs-0",
        "epochs-neg",
        "batch-0",
        "batch-huge",
        "workers-neg",
        "max-steps-neg",
        "max-steps-0",
    ],
)
def test_out_of_range_options_are_refused_before_any_work(tiny, tmp_path, cli, extra, line):
    recipe, run = recipe_file(tmp_path), tmp_path / "run"
    r = cli("train", "--data", tiny, "--recipe", recipe, "--out", run, *extra)
    assert r.code == 1 and r.error_lines == [line] and "Traceback" not in r.err
    assert not run.exists()


def test_out_of_range_recipe_values_name_the_file(tiny, tmp_path, cli):
    for key, value, problem in [
        ("workers", -2, "workers must be in [0, 256], got -2"),
        ("batch_size", 0, "batch_size must be in [1, 1024], got 0"),
        ("patience", 0, "patience must be in [1, 100000], got 0"),
        ("input_size", 1000000, "input_size must be in [1, 4096], got 1000000"),
        ("epochs", 10**9, "epochs must be in [1, 100000], got 1000000000"),
        ("optimizer", {"lr": 50.0}, "key 'optimizer': lr must be in (0, 10.0], got 50.0"),
        ("model", "resnet9000", "model 'resnet9000' is not a detection model detservo builds"),
        ("anchor_scales", [0.5, 0.1], "anchor_scales must satisfy 0 < min < max <= 1"),
        ("schedule", {"min_lr_factor": 2.0}, "key 'schedule': min_lr_factor must be in [0, 1]"),
    ]:
        recipe = recipe_file(tmp_path, **{key: value})
        r = cli("train", "--data", tiny, "--recipe", recipe, "--out", tmp_path / "run")
        assert r.code == 1 and len(r.error_lines) == 1, r.err
        assert r.error_lines[0].startswith(f"error: {recipe}: {problem}")
    assert not (tmp_path / "run").exists()
    with pytest.raises(DetservoError, match="max steps per epoch must be >= 1, got -1"):
        train(tiny, recipe_from_checkpoint(BASE), tmp_path / "api", max_steps_per_epoch=-1)
    assert not (tmp_path / "api").exists()


def test_without_a_val_split_no_map_is_printed(tiny, tmp_path, cli):
    (tiny / "annotations" / "val.json").unlink()
    recipe, run = recipe_file(tmp_path, epochs=2), tmp_path / "run"
    r = run_cli(cli, tiny, recipe, run)
    assert r.code == 0, r.err
    history = load_checkpoint(run / "weights" / "best.pt")["history"]
    best = min(history, key=lambda row: row["loss"])
    assert r.out.strip() == (
        f"no validation (the dataset has no val split): weights/best.pt is epoch "
        f"{best['epoch']} (lowest training loss {best['loss']:.4f}), weights/last.pt epoch 2; "
        f"run folder {run}"
    )
    assert "mAP" not in r.out


def test_with_a_val_split_the_best_map_and_its_epoch_are_printed(tiny, one_epoch_run, cli):
    run = one_epoch_run
    r = cli("train", "--data", tiny, "--out", run, "--resume")  # finished: nothing to train
    assert r.code == 0, r.err
    ckpt = load_checkpoint(run / "weights" / "best.pt")
    assert ckpt["best_epoch"] == 1
    assert r.out.strip() == (
        f"best val mAP@0.5 {ckpt['best_map']:.4f} (epoch 1, weights/best.pt); run folder {run}"
    )
