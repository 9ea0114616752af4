"""The dataset spec (``dataset.yaml``): the single source of class names and
physical object sizes. It travels from the dataset into checkpoints, from there
into the handoff card, and the servo reads the sizes from the card.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from detservo.config import from_dict, read_yaml, to_dict
from detservo.errors import ConfigError

_NAME = re.compile(r"^[^\s].*$")


@dataclass(frozen=True)
class ClassSpec:
    """One class. ``width`` and ``height`` are the physical sizes in metres used for
    triangulation (the known width across the silhouette, the height of the object
    above its support); None where unknown (an imported dataset)."""

    name: str
    width: float | None = None
    height: float | None = None

    def __post_init__(self):
        if not self.name or not _NAME.match(self.name) or self.name != self.name.strip():
            raise ValueError(f"class name {self.name!r} is empty or has surrounding spaces")
        for label, v in (("width", self.width), ("height", self.height)):
            if v is not None and not v > 0:
                raise ValueError(f"class '{self.name}': {label} must be > 0 metres, got {v}")


@dataclass(frozen=True)
class DatasetSpec:
    """Name, ordered classes (list index = category id), provenance (source, command...)."""

    name: str
    classes: tuple[ClassSpec, ...]
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if not self.classes:
            raise ValueError("a dataset needs at least one class")
        names = [c.name for c in self.classes]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"duplicate class name(s): {', '.join(dupes)}")

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.classes]

    def class_id(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise ConfigError(f"unknown class '{name}' (known: {', '.join(self.names)})") from None

    @classmethod
    def from_names(cls, name: str, names: list[str], **provenance: Any) -> DatasetSpec:
        return cls(
            name=name, classes=tuple(ClassSpec(n) for n in names), provenance=dict(provenance)
        )

    def with_provenance(self, **provenance: Any) -> DatasetSpec:
        return DatasetSpec(self.name, self.classes, {**self.provenance, **provenance})

    def to_dict(self) -> dict[str, Any]:
        d = to_dict(self)
        d["classes"] = [{k: v for k, v in c.items() if v is not None} for c in d["classes"]]
        return d

    def save(self, path: str | Path) -> None:
        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False), encoding="utf-8")

    @classmethod
    def load(cls, path: str | Path) -> DatasetSpec:
        return from_dict(cls, read_yaml(path) or {}, where=str(path))
