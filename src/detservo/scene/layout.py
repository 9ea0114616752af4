"""Machine layouts of the RCLL field, loaded from YAML (``resources/worlds/*.yaml``).

A layout names the field's extent (metres, map frame: x forward, y left, z up),
the height of its walls and the machines with their planar poses (x, y in metres,
yaw in radians, the machine frame of :mod:`detservo.scene.world`). Keys are strict::

    name: grasping-challenge
    field: {x: [-5.0, 0.0], y: [0.0, 5.0], wall_height: 0.5}
    machines:
      - {name: C-BS, type: BS, x: -0.475, y: 1.5, yaw: 1.5708}
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from detservo.config import load_config
from detservo.errors import ConfigError
from detservo.resources import shipped
from detservo.scene.world import World, add_field, add_machine

WORLDS_DIR = shipped("worlds")
"""The shipped layouts (package data)."""


@dataclass(frozen=True)
class MachineSpec:
    name: str
    type: Literal["BS", "CS", "RS", "DS", "SS"]
    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class FieldSpec:
    x: tuple[float, float]
    y: tuple[float, float]
    wall_height: float = 0.5

    def __post_init__(self):
        if not (self.x[0] < self.x[1] and self.y[0] < self.y[1]):
            raise ValueError(
                f"field extent must be [min, max] with min < max, got x={self.x}, y={self.y}"
            )
        if self.wall_height < 0:
            raise ValueError("wall_height must be >= 0")


@dataclass(frozen=True)
class Layout:
    name: str
    field: FieldSpec
    machines: tuple[MachineSpec, ...]
    team: Literal["cyan", "magenta"] = "cyan"
    description: str = ""

    def __post_init__(self):
        names = [m.name for m in self.machines]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"duplicate machine name(s): {', '.join(dupes)}")

    def machine(self, name: str) -> MachineSpec:
        for m in self.machines:
            if m.name == name:
                return m
        raise ConfigError(f"no machine '{name}' in layout '{self.name}'")


def load_layout(source: str | Path) -> Layout:
    """Load a layout: a YAML path, or the name of a shipped one (``grasping-challenge``)."""
    path = Path(source)
    if not path.suffix and not path.exists():
        path = WORLDS_DIR / f"{source}.yaml"
    return load_config(Layout, path)


def build_world(
    layout: Layout, rng: np.random.Generator | None = None, colour_variation: float = 0.08
) -> tuple[World, dict[str, np.ndarray]]:
    """The field and machines of ``layout``; returns the world and ``T_world_machine`` by name."""
    world = World()
    f = layout.field
    add_field(world, f.x, f.y, f.wall_height, rng=rng, colour_variation=colour_variation)
    poses = {}
    for m in layout.machines:
        poses[m.name] = add_machine(
            world,
            m.name,
            m.type,
            m.x,
            m.y,
            m.yaw,
            team=layout.team,
            rng=rng,
            colour_variation=colour_variation,
        )
    return world, poses
