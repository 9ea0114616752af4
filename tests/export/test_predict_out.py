"""`detservo predict --out`: one run's output, whole, in one folder; never inside a source."""

import errno
import json
from pathlib import Path

import pytest

from detservo.export import predict


def _images(toy_ds, n):
    return sorted((toy_ds / "images").rglob("*.jpg"))[:n]


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def _temporaries(folder: Path, name: str) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(f".{name}.tmp-"))


def test_a_second_run_into_an_existing_out_is_refused_and_overwrite_replaces_it_whole(
    exported, toy_ds, tmp_path, cli
):
    path, _ = exported
    first, second = _images(toy_ds, 2)
    out = tmp_path / "pred"
    assert cli("predict", "--model", path, first, "--out", out).code == 0
    before = _files(out)
    r = cli("predict", "--model", path, second, "--out", out)
    assert r.code == 1
    assert r.error_lines == [f"error: {out}: output exists (pass --overwrite to replace it)"]
    assert _files(out) == before
    r = cli("predict", "--model", path, second, "--out", out, "--overwrite")
    assert r.code == 0, r.err
    records = json.loads((out / "detections.json").read_text())
    # only the second run's frame: the first run's drawn image went with its folder
    assert sorted(_files(out)) == sorted(["detections.json", *(rec["image"] for rec in records)])
    assert [rec["source"] for rec in records] == [str(second)]
    assert _temporaries(tmp_path, "pred") == []


def test_a_run_that_finishes_second_into_one_new_out_fails_and_leaves_the_first(
    exported, toy_ds, tmp_path, cli, monkeypatch
):
    """Two runs at once: the one that finishes first publishes, the other is refused."""
    path, _ = exported
    image = _images(toy_ds, 1)[0]
    out = tmp_path / "pred"
    work = predict._predict_into

    def racing(*args, **kwargs):
        result = work(*args, **kwargs)
        out.mkdir()  # the other run finished first
        (out / "detections.json").write_text("[]")
        return result

    monkeypatch.setattr(predict, "_predict_into", racing)
    r = cli("predict", "--model", path, image, "--out", out)
    assert r.code == 1 and len(r.error_lines) == 1
    assert r.error_lines[0].startswith(f"error: {out}: output appeared while this one was")
    assert _files(out) == {"detections.json": b"[]"}
    assert _temporaries(tmp_path, "pred") == []


def test_an_out_inside_the_image_folder_is_refused_before_any_work(exported, toy_ds, tmp_path, cli):
    path, _ = exported
    shots = tmp_path / "shots"
    shots.mkdir()
    for image in _images(toy_ds, 3):
        (shots / image.name).write_bytes(image.read_bytes())
    before = _files(shots)
    out = shots / "drawn"
    r = cli("predict", "--model", path, shots, "--out", out)
    assert r.code == 1
    assert r.error_lines == [
        f"error: {out}: the output lies inside the input {shots}; write it elsewhere "
        "(beside the input is fine)"
    ]
    assert _files(shots) == before  # nothing written, nothing taken away
    one = next(shots.glob("*.jpg"))
    r = cli("predict", "--model", path, one, "--out", shots, "--overwrite")
    assert r.code == 1 and "the output contains the input" in r.err
    assert _files(shots) == before


def test_a_full_disk_leaves_no_drawn_frames_without_detections(
    exported, toy_ds, tmp_path, cli, monkeypatch
):
    path, _ = exported
    images = _images(toy_ds, 3)
    out = tmp_path / "pred"
    write_bytes = Path.write_bytes
    calls = []

    def full_after_one(self, data):
        calls.append(self)
        if len(calls) > 1:  # the second drawn frame: half of it lands, then ENOSPC
            write_bytes(self, data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device", str(self))
        return write_bytes(self, data)

    monkeypatch.setattr(Path, "write_bytes", full_after_one)
    r = cli("predict", "--model", path, *images, "--out", out)
    assert r.code == 1 and "Traceback" not in r.err
    assert len(r.error_lines) == 1
    assert r.error_lines[0].startswith(f"error: {out}: cannot be written (No space left on")
    assert not out.exists()
    assert _temporaries(tmp_path, "pred") == []


@pytest.mark.parametrize("source", ["folder", "file"])
def test_an_out_beside_the_sources_is_fine(exported, toy_ds, tmp_path, cli, source):
    path, _ = exported
    shots = tmp_path / "shots"
    shots.mkdir()
    image = _images(toy_ds, 1)[0]
    (shots / image.name).write_bytes(image.read_bytes())
    given = shots if source == "folder" else shots / image.name
    r = cli("predict", "--model", path, given, "--out", tmp_path / "shots-drawn")
    assert r.code == 0, r.err
