"""The CLI checks option ranges and output paths before a command starts its work.

Each bad value is answered with one line naming the option (or the output path) and
exit code 1. The inputs the commands are given do not exist: an error about them would
mean the work had started before the check.
"""

import os
from pathlib import Path

import pytest

from detservo.cli import _check_out
from detservo.errors import DetservoError

MISSING = "no-such-input"
TASK = ("--task", "pick:C-BS:output")
SIM = ("sim", "--model", f"{MISSING}.onnx", *TASK)
BENCH = ("bench", "--model", f"{MISSING}.onnx")

RANGE_CASES = [
    ((*SIM, "--noise", "-3"), "--noise must be >= 0, got -3.0"),
    ((*SIM, "--noise", "nan"), "--noise must be >= 0, got nan"),
    ((*SIM, "--miss", "1.5"), "--miss must be in [0, 1], got 1.5"),
    ((*SIM, "--miss", "-0.1"), "--miss must be in [0, 1], got -0.1"),
    ((*SIM, "--slip", "-1"), "--slip must be >= 0, got -1.0"),
    ((*SIM, "--false-positives", "-1"), "--false-positives must be >= 0, got -1.0"),
    ((*SIM, "--score", "1.5"), "--score must be in [0, 1], got 1.5"),
    ((*SIM, "--latency", "-0.1"), "--latency must be >= 0, got -0.1"),
    ((*BENCH, "--latency", "nan"), "--latency must be >= 0, got nan"),
    ((*BENCH, "--workers", "0"), "--workers must be >= 1, got 0"),
    ((*BENCH, "--workers", "-2"), "--workers must be >= 1, got -2"),
    ((*BENCH, "--attempts", "0"), "--attempts must be >= 1, got 0"),
    ((*BENCH, "--miss", "2"), "--miss must be in [0, 1], got 2.0"),
    ((*BENCH, "--noise", "inf"), "--noise must be >= 0, got inf"),
    ((*BENCH, "--slip", "-0.5"), "--slip must be >= 0, got -0.5"),
    ((*BENCH, "--false-positives", "-1"), "--false-positives must be >= 0, got -1.0"),
    (("data", "preview", MISSING, "--n", "0", "--out", "p.png"), "--n must be >= 1, got 0"),
    (
        ("data", "augment", MISSING, "--recipe", "r.yaml", "--out", "o", "--copies", "0"),
        "--copies must be >= 1, got 0",
    ),
    (("data", "synth", "--out", "o", "--n", "0", "--config", MISSING), "--n must be >= 1"),
    (
        ("data", "synth", "--out", "o", "--workers", "0", "--config", MISSING),
        "--workers must be >= 1, got 0",
    ),
    (
        ("data", "servo-frames", "--out", "o", "--n", "0", "--protocol", MISSING),
        "--n must be >= 1, got 0",
    ),
    (
        ("data", "servo-frames", "--out", "o", "--every", "0", "--protocol", MISSING),
        "--every must be >= 1, got 0",
    ),
    (("eval", "--data", MISSING, "--model", "m.onnx", "--threads", "0"), "--threads must be"),
    (("predict", MISSING + ".jpg", "-m", "m.onnx", "--out", "o", "--threads", "0"), "--threads"),
    (("predict", MISSING + ".jpg", "-m", "m.onnx", "--out", "o", "--score", "-1"), "--score"),
    (("export", MISSING + ".pt", "--out", "e.onnx", "--proposals", "0"), "--proposals must"),
    (
        ("export", MISSING + ".pt", "--out", "e.onnx", "--score-threshold", "1"),
        "--score-threshold must",
    ),
]


@pytest.mark.parametrize(
    ("args", "message"), RANGE_CASES, ids=[f"{' '.join(a[:2])} {m}" for a, m in RANGE_CASES]
)
def test_out_of_range_options_are_refused_before_any_work(
    args, message, cli, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    r = cli(*args)
    assert r.code == 1, r.err
    assert r.error_lines == [f"error: {message}"] or (
        len(r.error_lines) == 1 and r.error_lines[0].startswith(f"error: {message}")
    ), r.err
    assert "Traceback" not in r.err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_a_usage_error_is_one_line_with_exit_code_2(cli):
    r = cli("sim", "--model", "oracle", *TASK, "--start", "abc")
    assert r.code == 2
    assert len(r.err.strip().splitlines()) == 1, r.err
    assert r.err.startswith("error: detservo sim: Invalid value for '--start'")
    assert "see 'detservo sim --help'" in r.err
    r = cli("sim", "--model", "oracle")
    assert r.code == 2 and r.error_lines == [
        "error: detservo sim: Missing option '--task' (see 'detservo sim --help')"
    ]


# every command with an output, "OUT" standing for it; the inputs do not exist
OUT_CASES = {
    "data import --out": ("folder", ["data", "import", MISSING, "-f", "darknet", "--out", "OUT"]),
    "data import --json": (
        "file",
        ["data", "import", MISSING, "-f", "darknet", "--out", "ok", "--json", "OUT"],
    ),
    "data export": ("folder", ["data", "export", MISSING, "-f", "yolo", "--out", "OUT"]),
    "data validate --json": ("file", ["data", "validate", MISSING, "--json", "OUT"]),
    "data merge": ("folder", ["data", "merge", MISSING, MISSING + "2", "--out", "OUT"]),
    "data stats --plot": ("file", ["data", "stats", MISSING, "--plot", "OUT"]),
    "data preview": ("file", ["data", "preview", MISSING, "--out", "OUT"]),
    "data augment": ("folder", ["data", "augment", MISSING, "--recipe", "r.yaml", "--out", "OUT"]),
    "data synth": ("folder", ["data", "synth", "--out", "OUT", "--n", "2", "--config", MISSING]),
    "data servo-frames": (
        "folder",
        ["data", "servo-frames", "--out", "OUT", "--n", "2", "--protocol", MISSING],
    ),
    "eval": ("folder", ["eval", "--data", MISSING, "--model", "m.onnx", "--out", "OUT"]),
    "export": ("file", ["export", MISSING + ".pt", "--out", "OUT"]),
    "predict": ("folder", ["predict", MISSING + ".jpg", "-m", "m.onnx", "--out", "OUT"]),
    "perf": ("file", ["perf", "--group", MISSING, "--out", "OUT"]),
    "sim": ("folder", ["sim", "--model", MISSING + ".onnx", *TASK, "--out", "OUT"]),
    "bench": ("folder", ["bench", "--model", MISSING + ".onnx", "--out", "OUT"]),
    "train": (
        "folder",
        ["train", "--data", MISSING, "--recipe", MISSING + ".yaml", "--out", "OUT"],
    ),
}


def _run_with_out(cli, args, out):
    return cli(*[str(out) if a == "OUT" else a for a in args])


@pytest.mark.parametrize("case", list(OUT_CASES))
def test_an_output_under_a_file_is_refused_before_any_work(case, cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f").write_text("a file, not a folder")
    out = tmp_path / "f" / "sub" / ("out.png" if OUT_CASES[case][0] == "file" else "out")
    r = _run_with_out(cli, OUT_CASES[case][1], out)
    assert r.code == 1, r.err
    assert r.error_lines == [
        f"error: {out}: cannot be written: {tmp_path / 'f'} is not a folder"
    ], r.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux /proc")
@pytest.mark.parametrize("case", ["data import --out", "data stats --plot", "sim", "bench"])
def test_an_output_in_proc_is_refused_before_any_work(case, cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = _run_with_out(cli, OUT_CASES[case][1], "/proc/x")
    assert r.code == 1, r.err
    assert len(r.error_lines) == 1
    assert r.error_lines[0].startswith(
        "error: /proc/x: cannot be written: nothing can be created in /proc ("
    ), r.err


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes anywhere")
def test_an_output_in_a_read_only_folder_is_refused(cli, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        r = cli(*SIM[:3], *TASK, "--out", ro / "a" / "b")
        assert r.code == 1
        assert r.error_lines[0].startswith(f"error: {ro / 'a' / 'b'}: cannot be written")
        assert str(ro) in r.error_lines[0]
    finally:
        ro.chmod(0o700)


def test_an_output_of_the_wrong_kind_is_refused(cli, tmp_path):
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir").mkdir()
    r = cli("sim", "--model", "oracle", *TASK, "--out", tmp_path / "file")
    assert r.error_lines == [f"error: {tmp_path / 'file'}: exists and is not a folder"]
    r = cli("perf", "--group", MISSING, "--out", tmp_path / "dir")
    assert r.error_lines == [f"error: {tmp_path / 'dir'}: is a folder, not a file"]


def test_the_check_creates_nothing(tmp_path):
    _check_out(tmp_path / "a" / "b" / "c")
    _check_out(tmp_path / "x.json", "file")
    _check_out(tmp_path / "new", "new")
    _check_out(None)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(DetservoError, match="is not a folder"):
        (tmp_path / "f").write_text("")
        _check_out(tmp_path / "f" / "x.png", "file")
