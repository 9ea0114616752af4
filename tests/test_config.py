from dataclasses import dataclass, field
from typing import Literal

import pytest

from detservo.config import from_dict, load_config, to_dict
from detservo.errors import ConfigError


@dataclass
class Inner:
    rate: float
    mode: Literal["a", "b"] = "a"


@dataclass
class Outer:
    name: str
    inner: Inner
    sizes: tuple[int, ...] = (1, 2)
    extra: dict[str, float] = field(default_factory=dict)
    maybe: int | None = None


def test_valid_config_round_trips():
    cfg = from_dict(
        Outer, {"name": "x", "inner": {"rate": 2, "mode": "b"}, "sizes": [3], "maybe": 4}
    )
    assert cfg == Outer("x", Inner(2.0, "b"), (3,), {}, 4)
    assert from_dict(Outer, to_dict(cfg)) == cfg


def test_unknown_key_names_key_and_file(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("name: x\ninner:\n  rate: 1\n  rait: 2\n")
    with pytest.raises(ConfigError) as info:
        load_config(Outer, path)
    assert str(path) in str(info.value)
    assert "inner.rait" in str(info.value)


@pytest.mark.parametrize(
    ("data", "fragment"),
    [
        ({"inner": {"rate": 1}}, "missing required key 'name'"),
        ({"name": 3, "inner": {"rate": 1}}, "key 'name': expected str"),
        ({"name": "x", "inner": {"rate": "fast"}}, "key 'inner.rate': expected float"),
        ({"name": "x", "inner": {"rate": 1, "mode": "c"}}, "'c' is not one of"),
        ({"name": "x", "inner": {"rate": 1}, "sizes": [1, "2"]}, "sizes[1]"),
        ({"name": "x", "inner": {"rate": True}}, "expected float"),
    ],
)
def test_bad_values_are_refused(data, fragment):
    with pytest.raises(ConfigError) as info:
        from_dict(Outer, data, where="f.yaml")
    assert fragment in str(info.value)
    assert str(info.value).startswith("f.yaml: ")


def test_yaml_syntax_error_names_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: x\ninner: [1, 2\n")
    with pytest.raises(ConfigError) as info:
        load_config(Outer, path)
    assert f"{path}:" in str(info.value)
