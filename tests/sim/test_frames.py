"""``detservo data servo-frames``: the servo's own frames as a canonical dataset."""

from __future__ import annotations

import json

import pytest

from detservo.datasets.canonical import load


def _records(root):
    out = {}
    for f in sorted((root / "annotations").glob("*.json")):
        out[f.stem] = json.loads(f.read_text())
    return out


@pytest.mark.slow
def test_servo_frames_dataset_keeps_attempts_whole_and_repeats_itself(tmp_path, cli):
    args = ("--n", 12, "--every", 40, "--protocol", "paper-100")
    r = cli("data", "servo-frames", "--out", tmp_path / "a", *args)
    assert r.code == 0, r.err
    assert "wrote" in r.out and "12 frames" in r.out
    ds = load(tmp_path / "a")
    assert ds.spec.name == "a"  # named after --out, as the other dataset writers name theirs
    assert [c.name for c in ds.spec.classes] == ["workpiece", "conveyor", "slide"]
    assert ds.spec.provenance["every"] == 40
    records = _records(tmp_path / "a")
    assert sum(len(d["images"]) for d in records.values()) == 12
    split_of_attempt = {}
    for split, d in records.items():
        for img in d["images"]:
            attempt = img["servo"]["attempt"]
            assert split_of_attempt.setdefault(attempt, split) == split
            assert img["servo"]["frame"] % 40 == 0
            assert (img["width"], img["height"]) == (640, 480)
        for a in d["annotations"]:
            x, y, w, h = a["bbox"]
            assert w > 0 and h > 0 and x >= 0 and y >= 0 and x + w <= 640 and y + h <= 480
    assert len(split_of_attempt) >= 2  # 12 frames at every 40th need more than one attempt
    assert sum(len(d["annotations"]) for d in records.values()) > 0

    r = cli("data", "servo-frames", "--out", tmp_path / "b", *args, "--name", "frames-b")
    assert r.code == 0, r.err
    assert load(tmp_path / "b").spec.name == "frames-b"
    for split in records:
        a = (tmp_path / "a" / "annotations" / f"{split}.json").read_text()
        b = (tmp_path / "b" / "annotations" / f"{split}.json").read_text()
        assert json.loads(a)["annotations"] == json.loads(b)["annotations"]
    first = sorted((tmp_path / "a" / "images").rglob("*.png"))[0]
    twin = tmp_path / "b" / "images" / first.relative_to(tmp_path / "a" / "images")
    assert first.read_bytes() == twin.read_bytes()


def test_servo_frames_refuses_an_existing_folder_and_bad_counts(tmp_path, cli):
    (tmp_path / "x").mkdir()
    r = cli("data", "servo-frames", "--out", tmp_path / "x", "--n", 2)
    assert r.code == 1 and "--overwrite" in r.err
    r = cli("data", "servo-frames", "--out", tmp_path / "y", "--n", 0)
    assert r.code == 1 and "--n" in r.err and not (tmp_path / "y").exists()
    r = cli("data", "servo-frames", "--out", tmp_path / "y", "--n", 2, "--every", 0)
    assert r.code == 1 and "--every" in r.err and not (tmp_path / "y").exists()
