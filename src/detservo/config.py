"""Typed configuration loaded from YAML with strict keys.

A config is a (frozen or plain) dataclass. :func:`from_dict` builds one from a
mapping and refuses, with the file and the dotted key named, anything it does not
understand: an unknown or misspelt key, a missing required key, a value of the
wrong type. Nothing falls back silently to a default.

Supported field types: ``bool``, ``int``, ``float`` (ints accepted), ``str``,
``pathlib.Path``, ``Literal[...]``, ``X | None``, ``list[T]``, ``tuple[T, ...]``,
fixed ``tuple[A, B]``, ``dict[str, T]`` and nested dataclasses.

Every YAML file detservo reads is parsed by :func:`parse_yaml` (:func:`read_yaml`
for a path) through :class:`SafeLoader`: ``yaml.SafeLoader`` that refuses recursive
aliases, aliases that repeat more than ``MAX_ALIAS_VALUES`` values (so a kilobyte
"billion laughs" file cannot take minutes and gigabytes) and nesting deeper than
``MAX_NESTING``. :func:`parse_json` parses JSON with the same one-line errors, a
document nested too deeply for the parser included.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

import yaml

from detservo.errors import ConfigError

C = TypeVar("C")

MAX_ALIAS_VALUES = 10_000
"""How many values YAML aliases (``*name``) may repeat in one document, in all."""

MAX_NESTING = 100
"""How deep YAML collections may nest (detservo's files nest a handful of levels)."""


class SafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that bounds what aliases expand to and how deep values nest.

    After a document is composed (aliases are then references to shared nodes,
    nothing is copied yet), the size of the document with every alias expanded is
    counted in linear time. A recursive alias, aliases that would repeat more than
    ``MAX_ALIAS_VALUES`` values, or collections nested deeper than ``MAX_NESTING``
    raise a ``yaml.YAMLError`` naming the line. (The depth check also keeps
    PyYAML's scanner, which is quadratic in the flow nesting depth, fast.)
    """

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def fetch_flow_collection_start(self, TokenClass):
        if self.flow_level >= MAX_NESTING:
            raise yaml.scanner.ScannerError(
                None, None, f"nested deeper than {MAX_NESTING} levels", self.get_mark()
            )
        super().fetch_flow_collection_start(TokenClass)

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_NESTING:
                raise yaml.composer.ComposerError(
                    None,
                    None,
                    f"nested deeper than {MAX_NESTING} levels",
                    self.peek_event().start_mark,
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def compose_document(self):
        node = super().compose_document()
        if node is not None:
            _check_aliases(node)
        return node


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _check_aliases(root: yaml.Node) -> None:
    """Raise ComposerError for a cycle or an alias expansion over MAX_ALIAS_VALUES."""
    expanded: dict[int, int] = {}  # id(node) -> values in its subtree, aliases expanded
    open_nodes: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    distinct = 0
    while stack:
        node, finished = stack.pop()
        if finished:
            open_nodes.discard(id(node))
            expanded[id(node)] = 1 + sum(expanded[id(c)] for c in _children(node))
            if expanded[id(node)] - distinct > MAX_ALIAS_VALUES:
                raise yaml.composer.ComposerError(
                    None,
                    None,
                    f"aliases repeat more than {MAX_ALIAS_VALUES:,} values (an alias bomb?)",
                    node.start_mark,
                )
            continue
        if id(node) in expanded:
            continue
        distinct += 1
        open_nodes.add(id(node))
        stack.append((node, True))
        for child in _children(node):
            if id(child) in open_nodes:
                raise yaml.composer.ComposerError(
                    None, None, "recursive alias (a value that contains itself)", child.start_mark
                )
            if id(child) not in expanded:
                stack.append((child, False))


def parse_yaml(text: str, where: str | Path = "<yaml>") -> Any:
    """Parse YAML text with :class:`SafeLoader`; any problem becomes a one-line ConfigError."""
    try:
        return yaml.load(text, Loader=SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f"{where}:{mark.line + 1}" if mark is not None else str(where)
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ConfigError(f"invalid YAML: {problem}", where=line) from None
    except RecursionError:  # a parser limit not covered by SafeLoader's own depth check
        raise ConfigError("invalid YAML: nested too deeply", where=where) from None


def parse_json(text: str, where: str | Path = "<json>") -> Any:
    """Parse JSON text; a syntax error or too deep a nesting becomes a one-line ConfigError."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"invalid JSON at line {exc.lineno}: {exc.msg}", where=where) from None
    except RecursionError:
        raise ConfigError("invalid JSON: nested too deeply", where=where) from None


def read_yaml(path: str | Path) -> Any:
    """Parse a YAML file (see :func:`parse_yaml`); a missing or non-UTF-8 file is a ConfigError."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("file not found", where=path) from None
    except IsADirectoryError:
        raise ConfigError("is a directory, not a file", where=path) from None
    except UnicodeDecodeError:
        raise ConfigError("not UTF-8 text", where=path) from None
    return parse_yaml(text, path)


def load_config(cls: type[C], source: str | Path | Mapping[str, Any]) -> C:
    """Build dataclass ``cls`` from a YAML path or an already-parsed mapping."""
    if isinstance(source, Mapping):
        return from_dict(cls, source, where="<dict>")
    data = read_yaml(source)
    if data is None:
        data = {}
    return from_dict(cls, data, where=str(source))


def from_dict(cls: type[C], data: Any, where: str = "<dict>", key: str = "") -> C:
    """Convert ``data`` into dataclass ``cls``, checking every key and type."""
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"{_label(key)}expected a mapping, got {type(data).__name__}", where=where
        )
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = [k for k in data if k not in fields]
    if unknown:
        known = ", ".join(fields) or "none"
        raise ConfigError(
            f"unknown key '{_join(key, str(unknown[0]))}' (known keys: {known})", where=where
        )
    kwargs: dict[str, Any] = {}
    for name, field in fields.items():
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], where, _join(key, name))
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise ConfigError(f"missing required key '{_join(key, name)}'", where=where)
    try:
        obj = cls(**kwargs)
    except (ValueError, TypeError) as exc:  # __post_init__ validation
        raise ConfigError(f"{_label(key)}{exc}", where=where) from None
    return obj


def to_dict(obj: Any) -> Any:
    """The plain-data (YAML/JSON-ready) form of a config dataclass."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _convert(tp: Any, value: Any, where: str, key: str) -> Any:
    origin = get_origin(tp)
    args = get_args(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        errors = []
        for option in options:
            try:
                return _convert(option, value, where, key)
            except ConfigError as exc:
                errors.append(exc.problem)
        raise ConfigError(
            errors[0]
            if len(errors) == 1
            else f"{_label(key)}{value!r} fits none of {_typename(tp)}",
            where=where,
        )
    if origin is Literal:
        if value in args:
            return value
        choices = ", ".join(repr(a) for a in args)
        raise ConfigError(f"{_label(key)}{value!r} is not one of {choices}", where=where)
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where, key)
    if origin in (list, typing.List):  # noqa: UP006
        if not isinstance(value, list):
            raise _type_error(tp, value, where, key)
        return [_convert(args[0], v, where, f"{key}[{i}]") for i, v in enumerate(value)]
    if origin in (tuple, typing.Tuple):  # noqa: UP006
        if not isinstance(value, (list, tuple)):
            raise _type_error(tp, value, where, key)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, where, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(
                f"{_label(key)}expected {len(args)} values, got {len(value)}", where=where
            )
        return tuple(
            _convert(a, v, where, f"{key}[{i}]")
            for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if origin in (dict, typing.Dict):  # noqa: UP006
        if not isinstance(value, Mapping):
            raise _type_error(tp, value, where, key)
        return {str(k): _convert(args[1], v, where, _join(key, str(k))) for k, v in value.items()}
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise _type_error(tp, value, where, key)
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _type_error(tp, value, where, key)
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise _type_error(tp, value, where, key)
    if tp is str:
        if isinstance(value, str):
            return value
        raise _type_error(tp, value, where, key)
    if tp is Path:
        if isinstance(value, (str, Path)):
            return Path(value)
        raise _type_error(tp, value, where, key)
    raise ConfigError(f"{_label(key)}unsupported config type {_typename(tp)}", where=where)


def _type_error(tp: Any, value: Any, where: str, key: str) -> ConfigError:
    return ConfigError(
        f"{_label(key)}expected {_typename(tp)}, got {type(value).__name__} {value!r}", where=where
    )


def _typename(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def _label(key: str) -> str:
    return f"key '{key}': " if key else ""
