"""The run folder's logs on a full disk: metrics.csv and train_log.jsonl grow by whole
records, so a later reader (``--resume``, a plot, a person) never meets a half line."""

import csv
import errno
import json
import os

import pytest

from detservo.training.loop import _Log


def _full_after_half(monkeypatch):
    """os.write lands half of what it is given, then fails as a full disk does."""
    real = os.write
    state = {"calls": 0}

    def write(fd, data):
        state["calls"] += 1
        if state["calls"] == 1:
            return real(fd, bytes(data)[: max(1, len(data) // 2)])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "write", write)


def test_a_full_disk_leaves_the_logs_as_they_were(tmp_path, monkeypatch):
    log = _Log(tmp_path, enabled=True)
    log.epoch({"epoch": 1, "loss": 12.5, "map50": 0.1})
    metrics = (tmp_path / "metrics.csv").read_bytes()
    events = (tmp_path / "train_log.jsonl").read_bytes()

    _full_after_half(monkeypatch)
    with pytest.raises(OSError, match="No space"):
        log.epoch({"epoch": 2, "loss": 11.0, "map50": 0.2})
    monkeypatch.undo()

    assert (tmp_path / "metrics.csv").read_bytes() == metrics
    assert (tmp_path / "train_log.jsonl").read_bytes() == events
    rows = list(csv.DictReader((tmp_path / "metrics.csv").open(newline="")))
    assert [r["epoch"] for r in rows] == ["1"]
    lines = (tmp_path / "train_log.jsonl").read_text().splitlines()
    assert [json.loads(x)["epoch"] for x in lines] == [1]


def test_the_logs_grow_by_one_record_an_epoch(tmp_path):
    log = _Log(tmp_path, enabled=True)
    for epoch in (1, 2, 3):
        log.epoch({"epoch": epoch, "loss": 10.0 / epoch})
    rows = list(csv.DictReader((tmp_path / "metrics.csv").open(newline="")))
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3]
    assert [float(r["loss"]) for r in rows] == [10.0, 5.0, 10.0 / 3]
    lines = (tmp_path / "train_log.jsonl").read_text().splitlines()
    assert [json.loads(x)["event"] for x in lines] == ["epoch"] * 3
