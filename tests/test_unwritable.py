"""A full disk, a read-only folder: one line naming the file, nothing half-written.

A full disk is simulated at the lowest level Python writes through: every file opened
for writing under the "disk" folder goes through the real ``open``, and the N-th one
writes half of its first chunk and then fails with ENOSPC, as a write on a full disk
does (its ``fileno`` is withheld, so that ``shutil`` copies through ``write`` too). A
read-only folder is simulated the same way (``mkdir`` and opening for writing fail with
EROFS), since ``chmod`` does not stop root, which CI may run as; the ``chmod`` variant
runs where it can.
"""

import builtins
import errno
import io
import os
import shutil
from pathlib import Path

import pytest

from detservo.errors import DetservoError

NO_SPACE = os.strerror(errno.ENOSPC)
READ_ONLY = os.strerror(errno.EROFS)


def _under(path, root: Path) -> bool:
    try:
        Path(os.path.abspath(os.fspath(path))).relative_to(root)
    except (TypeError, ValueError):
        return False
    return True


def _writing(mode: str) -> bool:
    return any(c in mode for c in "wax+")


class _FullFile:
    """A file whose first write lands half and then fails with ENOSPC."""

    def __init__(self, f):
        self._f = f

    def write(self, data):
        self._f.write(data[: len(data) // 2])
        self._f.flush()
        raise OSError(errno.ENOSPC, NO_SPACE, self._f.name)

    def fileno(self):
        raise io.UnsupportedOperation("fileno")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._f.close()

    def __getattr__(self, name):
        return getattr(self._f, name)


def _patch_open(monkeypatch, wrap):
    real = builtins.open

    def fake(file, mode="r", *args, **kwargs):
        return wrap(real, file, mode, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", fake)
    monkeypatch.setattr(io, "open", fake)


@pytest.fixture
def full_disk(tmp_path, monkeypatch):
    """A folder ``disk`` whose ``after``-th file written fails (call it to set ``after``)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    opened = []

    def fill(after: int = 0) -> Path:
        def wrap(real, file, mode, *args, **kwargs):
            f = real(file, mode, *args, **kwargs)
            if not (_writing(mode) and _under(file, disk)):
                return f
            opened.append(file)
            return _FullFile(f) if len(opened) > after else f

        _patch_open(monkeypatch, wrap)
        return disk

    return fill


def _read_only(monkeypatch, folder: Path) -> None:
    """Make ``folder`` refuse new entries and writes, as a read-only mount does."""
    folder = Path(os.path.abspath(folder))
    mkdir = os.mkdir

    def fake_mkdir(path, *args, **kwargs):
        if _under(path, folder):
            raise OSError(errno.EROFS, READ_ONLY, os.fspath(path))
        return mkdir(path, *args, **kwargs)

    def wrap(real, file, mode, *args, **kwargs):
        if _writing(mode) and _under(file, folder):
            raise OSError(errno.EROFS, READ_ONLY, os.fspath(file))
        return real(file, mode, *args, **kwargs)

    monkeypatch.setattr(os, "mkdir", fake_mkdir)
    _patch_open(monkeypatch, wrap)


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def _nothing_left(disk: Path) -> None:
    """No output and no temporary under ``disk``."""
    assert sorted(p.name for p in disk.iterdir()) == []


def _one_line(r, where) -> str:
    assert r.code == 1 and "Traceback" not in r.err, r.err
    assert len(r.error_lines) == 1, r.err
    assert r.error_lines[0].startswith(f"error: {where}: cannot be written"), r.err
    return r.error_lines[0]


# which errors are failed writes


def test_a_full_disk_is_a_failed_write_whatever_file_it_names(tmp_path):
    from detservo.outputs import write_failure

    out, tmp = tmp_path / "out", tmp_path / ".out.tmp-1"
    error = write_failure(OSError(errno.ENOSPC, NO_SPACE, str(tmp / "images" / "a.jpg")), out, tmp)
    assert str(error) == (
        f"{out}: cannot be written ({NO_SPACE}, writing images/a.jpg); nothing was written to it"
    )
    assert write_failure(OSError(errno.EDQUOT, "quota"), out, tmp) is not None
    assert write_failure(OSError(errno.EROFS, READ_ONLY, "/elsewhere"), out, tmp) is not None


def test_a_refused_permission_is_one_only_on_the_output(tmp_path):
    from detservo.outputs import write_failure

    out, tmp = tmp_path / "out", tmp_path / ".out.tmp-1"
    denied = os.strerror(errno.EACCES)
    assert write_failure(OSError(errno.EACCES, denied, str(tmp / "x")), out, tmp) is not None
    assert write_failure(OSError(errno.EACCES, denied, str(tmp_path)), out, tmp) is not None
    source = tmp_path / "src" / "a.jpg"  # an input that could not be read: not a write
    assert write_failure(OSError(errno.EACCES, denied, str(source)), out, tmp) is None
    assert write_failure(FileNotFoundError(errno.ENOENT, "gone", str(tmp)), out, tmp) is None
    assert write_failure(ValueError("x"), out, tmp) is None


def test_atomic_helpers_leave_the_target_as_it_was(tmp_path, full_disk):
    from detservo.atomic import atomic_dir, atomic_file

    disk = full_disk(after=1)
    (disk / "old.json").write_text("old")  # the first file: written whole
    with (
        pytest.raises(DetservoError, match="cannot be written"),
        atomic_file(disk / "old.json") as t,
    ):
        t.write_text("new")
    assert _files(disk) == {"old.json": b"old"}
    with pytest.raises(DetservoError, match="cannot be written"), atomic_dir(disk / "ds") as t:
        (t / "a.txt").write_text("a")
    assert _files(disk) == {"old.json": b"old"}
    assert sorted(p.name for p in disk.iterdir()) == ["old.json"]


# a full disk, through the CLI


def test_import_on_a_full_disk(toy_darknet, full_disk, cli):
    disk = full_disk(after=3)  # three images copied, then the disk is full
    before = _files(toy_darknet.parent)
    r = cli("data", "import", toy_darknet, "--format", "darknet", "--out", disk / "ds")
    line = _one_line(r, disk / "ds")
    assert NO_SPACE in line and "writing images/" in line
    _nothing_left(disk)
    assert _files(toy_darknet.parent) == before


def test_synth_on_a_full_disk(full_disk, cli):
    disk = full_disk(after=1)
    r = cli("data", "synth", "--out", disk / "synth", "--n", "3", "--workers", "1")
    assert NO_SPACE in _one_line(r, disk / "synth")
    _nothing_left(disk)


@pytest.mark.parametrize("fmt", ["yolo", "darknet", "coco"])
def test_data_export_on_a_full_disk(canonical, full_disk, cli, fmt):
    disk = full_disk(after=2)
    r = cli("data", "export", canonical, "--format", fmt, "--out", disk / "x")
    assert NO_SPACE in _one_line(r, disk / "x")
    _nothing_left(disk)


def test_sim_on_a_nearly_full_disk_leaves_no_invalid_sim_json(full_disk, cli):
    disk = full_disk(after=0)  # sim.json is the first file
    out = disk / "run"
    r = cli("sim", "--model", "oracle", "--task", "pick:C-BS:output", "--out", out)
    assert NO_SPACE in _one_line(r, out / "sim.json")
    assert not (out / "sim.json").exists()
    assert sorted(p.name for p in out.iterdir()) == []  # no temporary beside it


def test_bench_on_a_full_disk(full_disk, cli):
    disk = full_disk(after=1)  # attempts.csv written, results.json not
    out = disk / "bench"
    r = cli(
        "bench", "--model", "oracle", "--attempts", "1", "--method", "vs", "--workers", "1",
        "--out", out,
    )  # fmt: skip
    assert NO_SPACE in _one_line(r, out / "results.json")
    assert sorted(p.name for p in out.iterdir()) == ["attempts.csv"]


def test_a_write_outside_the_atomic_helpers_is_one_line(tmp_path, cli, monkeypatch):
    """What train's loop appends itself (metrics.csv): the CLI's last resort."""
    import detservo.training.loop as loop

    metrics = tmp_path / "run" / "metrics.csv"

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, NO_SPACE, str(metrics))

    monkeypatch.setattr(loop, "train", full)
    recipe = Path(__file__).resolve().parents[1] / "training" / "fast.yaml"
    r = cli("train", "--data", tmp_path / "ds", "--recipe", recipe, "--out", tmp_path / "run")
    assert r.code == 1 and "Traceback" not in r.err
    assert r.error_lines == [f"error: {metrics}: cannot be written ({NO_SPACE})"]


# checkpoints


def _state():
    torch = pytest.importorskip("torch")
    return {"model": {"w": torch.zeros(3)}, "model_name": "m", "epoch": 1}


def test_a_checkpoint_torch_cannot_write_is_one_line_and_the_old_one_stays(tmp_path, monkeypatch):
    torch = pytest.importorskip("torch")
    from detservo.training.checkpoint import save_checkpoint

    path = tmp_path / "weights" / "last.pt"
    save_checkpoint(path, _state())
    old = path.read_bytes()

    def full(obj, f, *args, **kwargs):  # what torch's zip writer says on a full disk
        Path(f).write_bytes(b"PK\x03\x04 half a checkpoint")
        raise RuntimeError(
            "[enforce fail at inline_container.cc:626] . unexpected pos 1088 vs 1004"
        )

    monkeypatch.setattr(torch, "save", full)
    with pytest.raises(DetservoError) as info:
        save_checkpoint(path, _state())
    assert str(info.value).startswith(f"{path}: cannot be written (torch: ")
    assert "\n" not in str(info.value)
    assert path.read_bytes() == old
    assert sorted(p.name for p in path.parent.iterdir()) == ["last.pt"]


def test_a_checkpoint_on_a_full_disk_through_python(tmp_path, monkeypatch):
    torch = pytest.importorskip("torch")
    from detservo.training.checkpoint import save_checkpoint

    path = tmp_path / "best.pt"

    def full(obj, f, *args, **kwargs):
        raise OSError(errno.ENOSPC, NO_SPACE, os.fspath(f))

    monkeypatch.setattr(torch, "save", full)
    with pytest.raises(DetservoError, match=f"{path}: cannot be written"):
        save_checkpoint(path, _state())
    assert list(tmp_path.iterdir()) == []


def test_other_torch_errors_are_not_taken_for_a_full_disk(tmp_path, monkeypatch):
    torch = pytest.importorskip("torch")
    from detservo.training.checkpoint import save_checkpoint

    def broken(obj, f, *args, **kwargs):
        raise RuntimeError("something else")

    monkeypatch.setattr(torch, "save", broken)
    with pytest.raises(RuntimeError, match="something else"):
        save_checkpoint(tmp_path / "x.pt", _state())


# read-only targets, refused before the work


def test_split_refuses_a_read_only_dataset_up_front(canonical, cli, monkeypatch):
    before = _files(canonical)
    _read_only(monkeypatch, canonical)
    r = cli("data", "split", canonical)
    line = _one_line(r, canonical / "annotations")
    assert f"nothing can be created in {canonical} ({READ_ONLY})" in line
    monkeypatch.undo()
    assert _files(canonical) == before


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes anywhere")
def test_split_refuses_a_chmod_read_only_dataset(canonical, cli):
    before = _files(canonical)
    canonical.chmod(0o555)
    try:
        r = cli("data", "split", canonical)
    finally:
        canonical.chmod(0o755)
    _one_line(r, canonical / "annotations")
    assert _files(canonical) == before


def _model_in(folder: Path, exported) -> Path:
    from detservo.export.card import card_path

    path, _ = exported
    folder.mkdir()
    shutil.copyfile(path, folder / path.name)
    shutil.copyfile(card_path(path), card_path(folder / path.name))
    return folder / path.name


def test_calibrate_refuses_a_model_in_a_read_only_folder_before_the_attempts(
    exported, tmp_path, cli, monkeypatch
):
    import detservo.sim.calibrate as calibrate
    from detservo.export.card import card_path

    model = _model_in(tmp_path / "ro", exported)
    before = _files(model.parent)
    ran = []
    monkeypatch.setattr(calibrate, "calibrate", lambda *a, **k: ran.append(1))
    _read_only(monkeypatch, model.parent)
    r = cli("calibrate", "--model", model, "--attempts", "1", "--class", "disc")
    _one_line(r, card_path(model))
    assert ran == []
    monkeypatch.undo()
    assert _files(model.parent) == before


def test_eval_write_card_refuses_a_model_in_a_read_only_folder_before_the_work(
    exported, toy_ds, tmp_path, cli, monkeypatch
):
    import detservo.evaluation.evaluate_models as evaluate
    from detservo.export.card import card_path

    model = _model_in(tmp_path / "ro", exported)
    before = _files(model.parent)
    ran = []
    monkeypatch.setattr(evaluate, "evaluate_models", lambda *a, **k: ran.append(1))
    _read_only(monkeypatch, model.parent)
    r = cli("eval", "--model", model, "--data", toy_ds, "--split", "val", "--write-card")
    _one_line(r, card_path(model))
    assert ran == []
    monkeypatch.undo()
    assert _files(model.parent) == before


def test_a_read_only_output_folder_is_refused_up_front(canonical, tmp_path, cli, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    _read_only(monkeypatch, ro)
    r = cli("data", "export", canonical, "--format", "yolo", "--out", ro / "x")
    assert f"nothing can be created in {ro} ({READ_ONLY})" in _one_line(r, ro / "x")


@pytest.mark.parametrize("fails", [0, 2], ids=["the-model", "the-card"])
def test_export_on_a_full_disk_leaves_no_model_without_its_card(
    ssd_checkpoint, full_disk, cli, fails
):
    disk = full_disk(after=fails)  # writes: the traced graph, it with metadata, the card
    out = disk / "m.onnx"
    r = cli("export", ssd_checkpoint, "--out", out)
    assert NO_SPACE in _one_line(r, out if fails == 0 else disk / "m.json")
    _nothing_left(disk)


def test_split_on_a_full_disk_keeps_the_annotations_as_they_were(canonical, full_disk, cli):
    dataset = canonical.parent / "disk" / "ds"
    shutil.copytree(canonical, dataset)
    full_disk(after=1)  # one split's annotations written, then the disk is full
    before = _files(dataset)
    r = cli("data", "split", dataset, "--seed", "3")
    assert NO_SPACE in _one_line(r, dataset / "annotations")
    assert _files(dataset) == before
    assert sorted(p.name for p in dataset.iterdir()) == ["annotations", "dataset.yaml", "images"]
