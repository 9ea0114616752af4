"""``detservo ros2``: refusals as one line, and the command's node serving a pick."""

import os
import random
import subprocess
import sys

import pytest

pytest.importorskip("cyclonedds", reason="the ros2 extra (pip install .[ros2])")

from detservo.ros2.config import default_config_path
from detservo.ros2.dds import loopback_config
from detservo.ros2.simrobot import run_robot


def test_print_config_is_the_shipped_file(cli):
    r = cli("ros2", "--model", "external", "--print-config")
    assert r.code == 0
    assert r.out == default_config_path().read_text(encoding="utf-8")


@pytest.mark.parametrize(
    "args,why",
    [
        (["--config", "{cfg}"], "topics.cmd_vel.type: 'geometry_msgs/msg/TwistStamped'"),
        (["--transport", "zenoh"], "--transport must be auto, dds or rclpy"),
        (["--domain", "300"], "--domain must be 0-232"),
        (["--duration", "-1"], "--duration"),
        (["--model", "model.pt"], "--model must be an exported .onnx or 'external'"),
    ],
)
def test_refusals_are_one_line(cli, tmp_path, args, why):
    cfg = tmp_path / "node.yaml"
    cfg.write_text("topics: {cmd_vel: {type: geometry_msgs/msg/TwistStamped}}\n", encoding="utf-8")
    args = [a.replace("{cfg}", str(cfg)) for a in args]
    r = cli("ros2", "--model", "external", "--duration", "0", *args)
    assert r.code == 1
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and why in lines[0]


def test_rclpy_transport_refused_without_rclpy(cli):
    if "rclpy" in sys.modules or __import__("importlib").util.find_spec("rclpy"):
        pytest.skip("rclpy is installed here")
    r = cli("ros2", "--model", "external", "--transport", "rclpy", "--duration", "0")
    assert r.code == 1 and "rclpy does not import" in r.err


def test_command_node_serves_a_pick_over_dds(tmp_path):
    domain = random.Random(os.getpid() + 7).randrange(1, 230)
    env = {**os.environ, "CYCLONEDDS_URI": loopback_config()}
    src = os.path.join(os.path.dirname(__file__), "..", "..", "src")
    env["PYTHONPATH"] = os.pathsep.join([os.path.abspath(src), env.get("PYTHONPATH", "")])
    cmd = [sys.executable, "-m", "detservo.cli", "ros2", "-m", "external", "--transport", "dds"]
    node = subprocess.Popen(
        [*cmd, "--domain", str(domain), "--duration", "90"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        os.environ["CYCLONEDDS_URI"] = env["CYCLONEDDS_URI"]
        log = run_robot("pick:C-BS:output", 3, domain)
    finally:
        os.environ.pop("CYCLONEDDS_URI", None)
        node.terminate()
        _out, err = node.communicate(timeout=20)
    assert log["success"], log["outcome"]
    assert "task pick:C-BS:output: Done" in err
