"""``detservo perf``: the project's benchmarks as one table.

Each stage keeps its benchmarks in a module of its own (``<stage>/perf.py``)
that defines ``run(quick: bool) -> list[PerfRow]``; this module only lists those
modules, runs them and formats the rows. Figures are medians over repeated runs,
with the thread count named.
"""

from __future__ import annotations

import importlib
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

PERF_MODULES: dict[str, str] = {
    "datasets": "detservo.datasets.perf",
    "scene": "detservo.scene.perf",
    "augment": "detservo.augment.perf",
    "training": "detservo.training.perf",
    "servo": "detservo.servo.perf",
    "sim": "detservo.sim.perf",
    "export": "detservo.export.perf",
    "ros2": "detservo.ros2.perf",
}


@dataclass
class PerfRow:
    group: str
    name: str
    value: float
    unit: str
    threads: int
    detail: str = ""


def median_time(
    fn: Callable[[], object],
    repeats: int = 5,
    warmup: int = 1,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    """Median time of ``fn()`` in seconds over ``repeats`` runs after ``warmup`` runs.

    ``clock`` is wall time by default; ``time.process_time`` gives this process's CPU
    time, which other processes on a shared machine do not inflate."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return statistics.median(times)


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict[str, object]:
    return {"cpu": cpu_name(), "cores": os.cpu_count(), "python": platform.python_version()}


def run(groups: list[str] | None = None, quick: bool = False) -> list[PerfRow]:
    """Run the benchmarks of ``groups`` (default: all) and return their rows."""
    names = groups or list(PERF_MODULES)
    unknown = [g for g in names if g not in PERF_MODULES]
    if unknown:
        from detservo.errors import DetservoError

        raise DetservoError(
            f"unknown perf group '{unknown[0]}' (groups: {', '.join(PERF_MODULES)})"
        )
    rows: list[PerfRow] = []
    for group in names:
        module = importlib.import_module(PERF_MODULES[group])
        rows.extend(module.run(quick=quick))
    return rows


def rows_to_json(rows: list[PerfRow]) -> dict[str, object]:
    return {"machine": machine_info(), "rows": [asdict(r) for r in rows]}
