from __future__ import annotations

import pytest

from detservo.config import read_yaml, to_dict
from detservo.errors import ConfigError
from detservo.servo.robot import ROBOTS_DIR, RobotConfig, load_robot


def test_shipped_robot_loads_with_reference_values():
    r = load_robot()
    assert isinstance(r, RobotConfig)
    assert (r.camera.fx, r.camera.cx, r.camera.width) == (618.43, 312.16, 640)
    assert r.base.x.v_max == 0.35 and r.base.yaw.tolerance == 0.010
    assert r.gripper.x.steps_per_m * 0.115 == pytest.approx(15330, rel=1e-3)
    assert r.gripper.max_speed_steps / r.gripper.z.steps_per_m == pytest.approx(0.015, rel=1e-3)
    assert r.tracking.weights == (0.4, 0.3, 0.15, 0.1, 0.05)
    assert r.sequencing.move_max_missed == 3 and r.sequencing.fine_tune_max_missed == 2


def test_misspelt_key_is_an_error_naming_key_and_file(tmp_path):
    data = read_yaml(ROBOTS_DIR / "robotino.yaml")
    data["base"]["x"]["v_maks"] = data["base"]["x"].pop("v_max")
    import yaml

    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as exc:
        load_robot(p)
    assert "base.x.v_maks" in str(exc.value) and "bad.yaml" in str(exc.value)


def test_invalid_values_are_refused():
    data = to_dict(load_robot())
    data["base"]["y"]["v_min"] = 1.0  # above v_max
    with pytest.raises(ConfigError, match="v_min"):
        load_robot(data)
    data = to_dict(load_robot())
    data["gripper"]["home"] = [0.5, 0.0, 0.0]
    with pytest.raises(ConfigError, match="home"):
        load_robot(data)
    data = to_dict(load_robot())
    data["camera"]["rate_hz"] = 10.0  # a frame every 0.1 s, the servo every 0.066 s
    with pytest.raises(ConfigError, match="frame period"):
        load_robot(data)
    data = to_dict(load_robot())
    data["sequencing"]["search_scan"] = [[0.1, 0.0], [0.1, 0.05]]  # y travel is +-0.0375
    with pytest.raises(ConfigError, match=r"search_scan point \(0.1, 0.05\)"):
        load_robot(data)
    with pytest.raises(ConfigError, match="no shipped robot"):
        load_robot("nosuchrobot")
