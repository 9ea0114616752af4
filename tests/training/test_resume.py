"""A run killed by Ctrl-C (SIGINT) mid-epoch and resumed ends with the weights of an
uninterrupted run, bit for bit, with augmentation on; repeating the command that started
a run with --resume continues it; a finished run has nothing left to do."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

from detservo.training.checkpoint import load_checkpoint
from detservo.training.data import DetectionDataset
from tests.training.test_run_semantics import BASE

REPO = Path(__file__).resolve().parents[2]
FAST = REPO / "training" / "fast.yaml"

KILLABLE = """
import signal, sys, time
from pathlib import Path
from detservo import cli
from detservo.training import loop

# Ctrl-C as a terminal delivers it, also where the test runner was started with SIGINT
# ignored (a background job of a non-interactive shell), which the child would inherit
signal.signal(signal.SIGINT, signal.default_int_handler)

marker, kill_at_step = Path(sys.argv[1]), int(sys.argv[2])
original = loop.Trainer._step

def step(self, images, targets, lr):
    if self.step == kill_at_step and not marker.exists():
        marker.write_text(str(self.epoch))  # the parent sends SIGINT now
        time.sleep(300)
    return original(self, images, targets, lr)

loop.Trainer._step = step
sys.exit(cli.main(sys.argv[3:]))
"""


def detservo(tmp_path, args, kill_at_step=None, timeout=600):
    """``detservo ARGS`` in a fresh process (one thread, as on a loaded machine); with
    ``kill_at_step``, SIGINT arrives once that many optimiser steps are done."""
    script = tmp_path / "killable.py"
    script.write_text(KILLABLE)
    marker = tmp_path / "marker"
    marker.unlink(missing_ok=True)
    if kill_at_step is None:
        marker.write_text("no kill")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO / "src")}
    cmd = [sys.executable, str(script), str(marker), str(kill_at_step or 0)]
    proc = subprocess.Popen(
        cmd + [str(a) for a in args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    if kill_at_step is not None:
        deadline = time.monotonic() + timeout
        while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert marker.exists(), proc.communicate()[1]
        proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


def weights(run):
    ckpt = load_checkpoint(run / "weights" / "last.pt")
    return ckpt, {**ckpt["model"], **{f"optimizer.{k}": v for k, v in optimizer_tensors(ckpt)}}


def optimizer_tensors(ckpt):
    for index, state in ckpt["optimizer"]["state"].items():
        for name, value in state.items():
            yield f"{index}.{name}", value


@pytest.mark.slow
@pytest.mark.parametrize("workers", [0, 1])
def test_a_run_killed_mid_epoch_resumes_to_the_same_weights(tiny, tmp_path, workers):
    """fast.yaml with its augmentation (augment-synth.yaml), 3 epochs of 2 steps: SIGINT
    after the first step of epoch 2, then the same command with --resume."""
    common = ["train", "--data", tiny, "--recipe", FAST, "--weights", "none", "--epochs", 3]
    common += ["--batch-size", 2, "--workers", workers, "--max-steps", 2]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    code, _, err = detservo(tmp_path, [*common, "--out", whole])
    assert code == 0, err
    code, _, err = detservo(tmp_path, [*common, "--out", cut], kill_at_step=3)
    assert code == 130, err
    last = cut / "weights" / "last.pt"
    assert err.strip().splitlines()[-1] == (
        f"interrupted in epoch 2's training; {last} holds epoch 1 of 3; resume with: "
        f"detservo train --data {tiny} --out {cut} --epochs 3 --workers {workers} "
        "--max-steps 2 --resume"
    )
    assert load_checkpoint(last)["epoch"] == 1
    code, _, err = detservo(tmp_path, [*common, "--out", cut, "--resume"])
    assert code == 0, err
    (a, wa), (b, wb) = weights(whole), weights(cut)
    assert a["epoch"] == b["epoch"] == 3 and a["step"] == b["step"] == 6
    assert [r["loss"] for r in a["history"]] == [r["loss"] for r in b["history"]]
    assert wa.keys() == wb.keys()
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


def test_an_epoch_of_augmented_images_does_not_depend_on_what_came_before(tiny):
    """Image i of epoch e is the same whether epoch e is read first or after others."""
    augment = REPO / "training" / "augment-synth.yaml"
    first, second = (DetectionDataset(load_train(tiny), augment, seed=3) for _ in range(2))
    for e in range(3):  # the second dataset reads epochs 0-2, the first only epoch 2
        second.set_pass(e, 0)
        seen = [second[i][0] for i in range(len(second))]
    first.set_pass(2, 0)
    assert all(torch.equal(first[i][0], seen[i]) for i in range(len(first)))
    first.set_pass(1, 0)
    assert not all(torch.equal(first[i][0], seen[i]) for i in range(len(first)))


def load_train(tiny):
    from detservo.datasets.canonical import load

    return load(tiny)["train"]


def recipe_file(tmp_path, **kw):
    path = tmp_path / "r.yaml"
    path.write_text(yaml.safe_dump({**BASE, **kw}))
    return path


def log_events(run):
    lines = (run / "train_log.jsonl").read_text().splitlines()
    return [json.loads(line)["event"] for line in lines]


def test_the_starting_command_with_resume_continues_the_run(tiny, tmp_path, cli):
    """--batch-size 2 on both runs, against a recipe of batch size 4; the recipe's own 3
    epochs against --epochs 1 on the command line."""
    recipe, run = recipe_file(tmp_path, batch_size=4, epochs=3), tmp_path / "run"
    start = ["train", "--data", tiny, "--recipe", recipe, "--out", run, "--batch-size", 2]
    start += ["--max-steps", 1]
    assert cli(*start, "--epochs", 1).code == 0
    r = cli(*start, "--epochs", 2, "--resume")
    assert r.code == 0, r.err
    ckpt = load_checkpoint(run / "weights" / "last.pt")
    assert ckpt["epoch"] == 2 and ckpt["recipe"]["batch_size"] == 2
    # the same command again: it has trained its 2 epochs, there is nothing left to do
    before = (run / "weights" / "last.pt").read_bytes()
    r = cli(*start, "--epochs", 2, "--resume")
    assert r.code == 0, r.err
    assert (
        "note: nothing left to do: the run has trained 2 of 2 epochs (pass --epochs N with "
        "N > 2 to train on)"
    ) in r.err
    assert r.out.startswith("best val mAP@0.5 ")
    assert (run / "weights" / "last.pt").read_bytes() == before
    assert log_events(run).count("epoch") == 2 and log_events(run).count("start") == 2
    # a value that does differ from the run's is still refused, naming where it came from
    r = cli(*start, "--epochs", 2, "--resume", "--train", "head")
    assert r.code == 1 and "--train head differs from the run's 'all'" in r.err


def test_resume_with_the_recipe_and_the_run_s_epochs_trains_no_more(tiny, tmp_path, cli):
    """The recipe says 3 epochs, the run was started with --epochs 1: resuming with the
    same command trains none (the recipe's 3 are not what the run was asked for)."""
    recipe, run = recipe_file(tmp_path, epochs=3), tmp_path / "run"
    start = ["train", "--data", tiny, "--recipe", recipe, "--out", run, "--epochs", 1]
    start += ["--max-steps", 1]
    assert cli(*start).code == 0
    r = cli(*start, "--resume")
    assert r.code == 0, r.err
    assert "nothing left to do: the run has trained 1 of 1 epochs" in r.err
    assert load_checkpoint(run / "weights" / "last.pt")["epoch"] == 1
