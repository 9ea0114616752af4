"""The bench: the reliability requirement on the paper's 100 attempts (at least 95
successes, no collision), the protocol files, determinism across worker counts, and the
CLI's outputs.

The reliability test runs the full paper-100 protocol for both methods through the
simulator (analytic oracle, no rendering) with 30 % missed detections, 3 px box noise and
10 % base slip, in 2 worker processes: about 70 s of CPU time, so about 40 s on 2 free
cores (more on a loaded machine)."""

from __future__ import annotations

import csv
import importlib.util
import json

import pytest
from typer.testing import CliRunner

from detservo.cli import app, main
from detservo.errors import DetservoError
from detservo.sim import bench as bm

# PNG plots need matplotlib (the ``train`` extra); a robot-only install writes the rest
HAVE_MATPLOTLIB = importlib.util.find_spec("matplotlib") is not None


@pytest.mark.slow
def test_paper_protocol_reliability_and_no_collisions():
    proto = bm.load_protocol("paper-100")
    cfg = bm.bench_config(miss=0.3, noise_px=3.0, slip=0.1)
    res = bm.run_bench(proto, bm.METHODS, cfg, workers=2)
    vs, ol = res["vs"], res["open-loop"]
    assert len(vs) == len(ol) == 100
    assert sum(r["success"] for r in vs) >= 95, [r for r in vs if not r["success"]]
    for rows in (vs, ol):
        assert not any(r["collision"] for r in rows)
        assert all(r["min_clearance_m"] is None or r["min_clearance_m"] > 0 for r in rows)
    # both methods met the same attempts, in order
    assert [(r["start"], r["task"]) for r in vs] == [(r["start"], r["task"]) for r in ol]


def test_protocol_layout_and_order():
    proto = bm.load_protocol("paper-100")
    a = bm.attempts(proto)
    assert len(a) == 100
    assert sum(x.task.startswith("pick") for x in a) == 70
    assert (a[13].start_index, a[13].task) == (1, proto.tasks[3])
    assert [x.index for x in bm.attempts(proto, 7)] == list(range(7))
    with pytest.raises(DetservoError):
        bm.attempts(proto, 101)


def test_protocol_unknown_key_is_an_error(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_text(
        "name: x\nlayout: paper-evaluation\nmode: attempts\nstarts: [[0, 0, 0]]\n"
        "tasks: [pick:C-BS:output]\nattemps: 3\n"
    )
    with pytest.raises(DetservoError, match="attemps"):
        bm.load_protocol(p)
    p.write_text(
        "name: x\nlayout: paper-evaluation\nmode: attempts\nstarts: [[0, 0, 0]]\n"
        "tasks: [grab:C-BS:output]\n"
    )
    with pytest.raises(DetservoError, match="pick"):
        bm.load_protocol(p)


def test_results_do_not_depend_on_workers():
    proto = bm.load_protocol("paper-100")
    cfg = bm.bench_config(miss=0.3, noise_px=3.0, slip=0.1)
    one = bm.run_bench(proto, ("vs",), cfg, n=3, workers=1)
    two = bm.run_bench(proto, ("vs",), cfg, n=3, workers=2)
    assert one == two


def test_summary_by_hand():
    rows = [
        {"kind": "pick", "success": True, "time_s": 10.0, "collision": False},
        {"kind": "pick", "success": False, "time_s": 50.0, "collision": True},
        {"kind": "put", "success": True, "time_s": 20.0, "collision": False},
        {"kind": "put", "success": True, "time_s": 40.0, "collision": False},
    ]
    s = bm.summarize(rows)
    assert s["pick"]["successes"] == 1 and s["pick"]["mean_time_s"] == 10.0
    assert s["put"]["median_time_s"] == 30.0
    assert s["all"]["attempts"] == 4 and s["all"]["collisions"] == 1
    assert s["all"]["mean_time_s"] == pytest.approx(70.0 / 3)


def test_state_times_by_hand():
    log = [
        {"t": 0.0, "to": "Search"},
        {"t": 4.0, "to": "MoveBaseAndGripper"},
        {"t": 6.5, "to": "Search"},
        {"t": 7.0, "to": "MoveBaseAndGripper"},
        {"t": 8.0, "to": "OpenLoopGrasp"},
        {"t": 19.0, "to": "Done"},
    ]
    assert bm.state_times(log, 19.0) == {
        "Search": 4.5,
        "MoveBaseAndGripper": 3.5,
        "OpenLoopGrasp": 11.0,
        "Done": 0.0,
    }


def test_bench_cli_writes_table_csv_json_and_figure(tmp_path):
    out = tmp_path / "b"
    r = CliRunner().invoke(
        app, ["bench", "--model", "oracle", "--attempts", "2", "--workers", "1", "--out", str(out)]
    )
    assert r.exit_code == 0, r.output
    assert "| vs | all | 2 |" in r.output and "| open-loop | all | 2 |" in r.output
    rows = list(csv.DictReader((out / "attempts.csv").read_text().splitlines()))
    assert len(rows) == 4 and {x["method"] for x in rows} == {"vs", "open-loop"}
    for x in rows:  # each attempt's time splits into Search, the approach and the grasp
        assert int(x["searches"]) >= 1
        assert 0 < float(x["search_s"]) + float(x["grasp_s"]) < float(x["time_s"])
    data = json.loads((out / "results.json").read_text())
    assert data["protocol"] == "paper-100"
    assert set(data["methods"]["vs"]) >= {"attempts", "successes", "mean_time_s", "median_time_s"}
    assert data["detector"] == {"model": "oracle"}
    figure = out / "figure5.png"
    assert figure.stat().st_size > 1000 if HAVE_MATPLOTLIB else not figure.exists()


def test_bench_cli_rejects_bad_method(capsys):
    assert main(["bench", "--model", "oracle", "--method", "icp"]) == 1
    assert "--method" in capsys.readouterr().err


def test_sim_cli_json_and_log(tmp_path, capsys):
    out = tmp_path / "s"
    r = CliRunner().invoke(
        app,
        [
            "sim",
            "--model",
            "oracle",
            "--task",
            "pick:C-BS:input",
            "--start",
            "6",
            "--out",
            str(out),
            "--json",
        ],
    )
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert {"success", "time_s", "task", "start", "transitions"} <= set(d)
    assert d["task"] == "pick:C-BS:input" and d["start"] == 6
    log = json.loads((out / "sim.json").read_text())
    assert log["transitions"] == d["transitions"] and log["trace"]
    for name in ("trajectory.png", "errors.png", "states.png"):
        plot = out / name
        assert plot.stat().st_size > 1000 if HAVE_MATPLOTLIB else not plot.exists()
    capsys.readouterr()
    assert main(["sim", "--model", "oracle", "--task", "pick:C-XX:input"]) == 1
    assert "C-XX" in capsys.readouterr().err


def test_bench_and_sim_take_a_robot_yaml(tmp_path):
    """A slower robot (base speed limits halved) takes longer on the same seeded attempt."""
    import yaml

    from detservo.servo.robot import ROBOTS_DIR

    src = ROBOTS_DIR / "robotino.yaml"
    robot = yaml.safe_load(src.read_text())
    for axis in ("x", "y", "yaw"):
        robot["base"][axis]["v_max"] /= 2
    path = tmp_path / "slow.yaml"
    path.write_text(yaml.safe_dump(robot))
    proto = bm.load_protocol("paper-100")
    fast = bm.run_bench(proto, ("vs",), n=1, workers=1)["vs"][0]
    slow = bm.run_bench(proto, ("vs",), n=1, workers=1, robot=str(path))["vs"][0]
    assert fast["success"] and slow["success"]
    assert slow["time_s"] > fast["time_s"]  # same seed: equal times if the YAML were ignored
    args = f"sim --model oracle --task {fast['task']} --start {fast['start']} --seed {fast['seed']}"
    r = CliRunner().invoke(app, [*args.split(), "--robot", str(path), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["time_s"] == pytest.approx(slow["time_s"])


def test_score_option_sets_the_exported_models_threshold(exported, capsys):
    """--score reaches the detector a worker builds; the default is the card's; the
    oracle has no threshold and a score outside [0, 1] is refused, each in one line."""
    import numpy as np

    path, card = exported
    default = bm._detector(str(path))
    assert default.model.score_threshold == card["postprocess"]["score_threshold"]
    frame = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    kept = default(frame)
    t = float(np.median([d.score for d in kept]))
    high = bm._shared("paper-evaluation", str(path), None, t)[3]  # as a bench worker builds it
    assert high.model.score_threshold == t
    fewer = high(frame)
    assert 0 < len(fewer) < len(kept)
    assert all(d.score > t for d in fewer)
    # results.json says which threshold a bench ran at
    assert bm.detector_info(str(path)) == {
        "model": str(path),
        "score_threshold": card["postprocess"]["score_threshold"],
    }
    assert bm.detector_info(str(path), t)["score_threshold"] == t
    assert main(["bench", "--model", "oracle", "--score", "0.2"]) == 1
    assert "oracle has none" in capsys.readouterr().err
    args = ["sim", "--model", str(path), "--task", "pick:C-BS:input", "--score", "1.5"]
    assert main(args) == 1
    assert "--score must be in [0, 1], got 1.5" in capsys.readouterr().err
