from dataclasses import dataclass, field
from typing import Literal

import pytest

from detservo.config import from_dict, load_config, parse_json, parse_yaml, read_yaml, to_dict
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


def alias_bomb(levels: int = 9) -> str:
    """About 500 bytes whose aliases expand to 9**levels values ("billion laughs")."""
    lines = ["l0: &l0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, levels)]
    return "\n".join(lines) + "\n"


def test_alias_bomb_is_refused_at_once(tmp_path):
    import time

    path = tmp_path / "bomb.yaml"
    path.write_text(alias_bomb())
    start = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        read_yaml(path)
    assert time.perf_counter() - start < 1
    # l4 is the first value whose expansion (9**5 values) is over the limit
    assert str(info.value) == (
        f"{path}:5: invalid YAML: aliases repeat more than 10,000 values (an alias bomb?)"
    )


def test_ordinary_aliases_still_work():
    text = "base: &base {rate: 1, mode: b}\ninner: *base\nother:\n  <<: *base\n  rate: 2\n"
    assert parse_yaml(text) == {
        "base": {"rate": 1, "mode": "b"},
        "inner": {"rate": 1, "mode": "b"},
        "other": {"rate": 2, "mode": "b"},
    }
    assert parse_yaml(alias_bomb(levels=4))["l3"][0][0][0] == ["x"] * 9  # 9**4 values: allowed


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        (
            "a: &a [1, *a]\n",
            "f.yaml:1: invalid YAML: recursive alias (a value that contains itself)",
        ),
        ("[" * 100_000, "f.yaml:1: invalid YAML: nested deeper than 100 levels"),
        ("- " * 100_000 + "x\n", "f.yaml:1: invalid YAML: nested deeper than 100 levels"),
    ],
)
def test_recursive_and_deep_yaml_is_one_line(text, problem):
    with pytest.raises(ConfigError) as info:
        parse_yaml(text, "f.yaml")
    assert str(info.value) == problem


def test_deep_json_is_one_line():
    with pytest.raises(ConfigError) as info:
        parse_json("[" * 100_000, "f.json")
    assert str(info.value) == "f.json: invalid JSON: nested too deeply"
    assert parse_json('{"a": [1, 2]}') == {"a": [1, 2]}
