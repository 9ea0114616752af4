"""Atomic outputs: no silent replacement when writers race, stale temporaries cleaned."""

import os
import subprocess
import sys
import threading

import pytest

from detservo import atomic
from detservo.atomic import atomic_dir, atomic_file, clean_stale
from detservo.datasets.canonical import DatasetWriter, load
from detservo.datasets.spec import ClassSpec, DatasetSpec
from detservo.errors import DetservoError


@pytest.fixture(params=["kernel", "lock"])
def primitive(request, monkeypatch):
    """Each test runs with the kernel's no-replace rename and with the lock-file fallback."""
    if request.param == "lock":
        monkeypatch.setattr(atomic, "_renameat2", None)
        monkeypatch.setattr(atomic, "_renamex_np", None)
    elif atomic._renameat2 is None and atomic._renamex_np is None:
        pytest.skip("no renameat2 / renamex_np on this platform")
    return request.param


def leftovers(folder, name):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(f".{name}.tmp-"))


def test_a_folder_that_appears_while_writing_is_not_replaced(tmp_path, primitive):
    out = tmp_path / "out"
    appeared = pytest.raises(DetservoError, match="output appeared while this one was being")
    with appeared, atomic_dir(out) as tmp:
        (tmp / "mine.txt").write_text("first")
        out.mkdir()  # another writer finished first
        (out / "theirs.txt").write_text("second")
    assert [p.name for p in out.iterdir()] == ["theirs.txt"]
    assert leftovers(tmp_path, "out") == []


def test_an_empty_folder_that_appears_is_not_replaced_either(tmp_path, primitive):
    # a plain os.rename replaces an empty folder without a word
    out = tmp_path / "out"
    with pytest.raises(DetservoError, match="pass --overwrite"), atomic_dir(out) as tmp:
        (tmp / "mine.txt").write_text("first")
        out.mkdir()
    assert list(out.iterdir()) == []


def test_two_dataset_writers_on_one_path_the_second_fails_the_first_stays(tmp_path, primitive):
    """Two writers both pass the start check; the one that finishes first wins."""
    spec = DatasetSpec(name="race", classes=(ClassSpec("cube", 0.04, 0.04),))
    out = tmp_path / "ds"
    both_started = threading.Barrier(2)
    first_done = threading.Event()
    errors = {}

    def write(name, images, wait_for_first):
        try:
            with DatasetWriter(out, spec) as w:
                both_started.wait(timeout=10)
                if wait_for_first:
                    first_done.wait(timeout=10)
                for i in range(images):
                    w.add_image("train", f"{name}{i}.jpg", 64, 48, [[1, 1, 9, 9]], [0])
        except DetservoError as exc:
            errors[name] = exc
        finally:
            if not wait_for_first:
                first_done.set()

    threads = [
        threading.Thread(target=write, args=("a", 3, False)),
        threading.Thread(target=write, args=("b", 2, True)),
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=20)
    assert list(errors) == ["b"]
    assert str(errors["b"]).startswith(f"{out}: output appeared while this one was being written")
    ds = load(out)
    assert [r["file_name"] for r in ds["train"].images] == ["a0.jpg", "a1.jpg", "a2.jpg"]
    assert leftovers(tmp_path, "ds") == []


def test_overwrite_swaps_the_folder_in(tmp_path, primitive):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with atomic_dir(out, overwrite=True) as tmp:
        (tmp / "new.txt").write_text("new")
    assert [p.name for p in out.iterdir()] == ["new.txt"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out.")] in ([], [".out.lock"])


def test_a_file_written_without_overwrite_refuses_one_that_appeared(tmp_path, primitive):
    out = tmp_path / "model.onnx"
    appeared = pytest.raises(DetservoError, match="output appeared")
    with appeared, atomic_file(out, overwrite=False) as tmp:
        tmp.write_text("mine")
        out.write_text("theirs")
    assert out.read_text() == "theirs"
    with pytest.raises(DetservoError, match="output exists"), atomic_file(out, overwrite=False):
        pass
    assert leftovers(tmp_path, "model.onnx") == []
    with atomic_file(out) as tmp:  # the default replaces, as checkpoints and reports need
        tmp.write_text("replaced")
    assert out.read_text() == "replaced"


def dead_pid():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_the_next_writer_removes_temporaries_of_dead_writers(tmp_path, capsys):
    dead = tmp_path / f".out.tmp-{atomic._HOST}-{dead_pid()}-0123abcd"
    (dead / "images").mkdir(parents=True)
    (dead / "images" / "a.jpg").write_bytes(b"x" * 1000)
    alive = tmp_path / f".out.tmp-{atomic._HOST}-{os.getppid()}-4567abcd"
    alive.mkdir()
    elsewhere = tmp_path / ".out.tmp-ffffffff-1-89abcdef"
    elsewhere.mkdir()
    other_target = tmp_path / f".outer.tmp-{atomic._HOST}-{dead_pid()}-0123abcd"
    other_target.mkdir()
    with atomic_dir(tmp_path / "out") as tmp:
        (tmp / "x").write_text("x")
    assert not dead.exists()
    assert alive.exists() and other_target.exists()  # a live writer's, another target's
    assert elsewhere.exists()
    err = capsys.readouterr().err
    assert f"note: {elsewhere}: temporary output of pid 1 on another host" in err
    assert str(alive) not in err


def test_a_temporary_of_unknown_owner_is_reported_not_removed(tmp_path, capsys):
    legacy = tmp_path / ".out.tmp-0123abcd"
    legacy.mkdir()
    assert clean_stale(tmp_path / "out") == []
    assert legacy.exists()
    err = capsys.readouterr().err.strip()
    assert err == (
        f"note: {legacy}: temporary output of a writer of unknown process; delete it if "
        f"nothing is writing {tmp_path / 'out'} any more"
    )


def test_a_killed_writer_leaves_a_temporary_that_the_next_one_cleans(tmp_path):
    out = tmp_path / "out"
    script = (
        "import os, signal, sys\n"
        "from detservo.atomic import atomic_dir, atomic_file\n"
        "with atomic_file(sys.argv[1] + '.json') as f:\n"
        "    f.write_text('half')\n"
        "    with atomic_dir(sys.argv[1]) as tmp:\n"
        "        (tmp / 'half.txt').write_text('half')\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    proc = subprocess.run([sys.executable, "-c", script, str(out)], timeout=60)
    assert proc.returncode == -9
    assert len(leftovers(tmp_path, "out")) == 1 and len(leftovers(tmp_path, "out.json")) == 1
    assert not out.exists()
    with atomic_dir(out) as tmp:
        (tmp / "whole.txt").write_text("whole")
    with atomic_file(tmp_path / "out.json") as tmp:
        tmp.write_text("{}")
    assert leftovers(tmp_path, "out") == [] and leftovers(tmp_path, "out.json") == []
    assert [p.name for p in out.iterdir()] == ["whole.txt"]
