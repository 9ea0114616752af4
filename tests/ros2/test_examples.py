"""examples/ros2: the package manifest names the message packages the node uses, the
robot config is one the node accepts, the launch file is Python that compiles and runs
``detservo ros2`` with options the command has."""

import ast
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds", reason="the ros2 extra (pip install .[ros2])")

from detservo.ros2.config import load_node_config
from detservo.ros2.msgs import MESSAGES

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "ros2"


def test_package_xml_depends_on_every_message_package():
    root = ET.parse(EXAMPLES / "package.xml").getroot()
    assert root.get("format") == "3"
    deps = {e.text for e in root.iter("exec_depend")}
    assert {name.split("/")[0] for name in MESSAGES} | {"builtin_interfaces"} <= deps


def test_robot_config_overlay_loads():
    cfg = load_node_config(EXAMPLES / "config" / "robotino.yaml")
    assert cfg.topics.cmd_vel.name == "robotino/cmd_vel"
    assert "compressed_image" not in cfg.roles("in")


def test_launch_file_runs_the_command_with_its_options(cli):
    tree = ast.parse((EXAMPLES / "launch" / "servo.launch.py").read_text(encoding="utf-8"))
    words = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)]
    options = [w for w in words if isinstance(w, str) and w.startswith("--")]
    assert "ros2" in words and options
    help_text = cli("ros2", "--help").out
    for opt in options:
        assert opt in help_text, opt
