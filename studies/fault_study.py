"""The servo and the open loop on a robot that is not perfect: each fault alone at three
levels, and the shipped ``realistic`` profile (the per-fault tables of docs/SERVO.md).

Every cell is one ``detservo bench`` run on ``paper-100`` (its command is printed and
stored), so any row can be re-run alone. The cells' outputs go under ``--out``; a cell
whose ``results.json`` is already there is read back, not re-run (``--fresh`` re-runs).
Per cell and method: successes, collisions, mean time of the successes (s), grasp error
median and 90th percentile (mm, the successful and failed grasps that reached the
fingers, from ``attempts.csv``).

Run: ``python studies/fault_study.py --group geometry --out runs/faults`` (oracle
detector, 50 attempts a cell), ``--group image`` (the shipped fast tier, image faults
only act on a detector that sees frames), ``--group realistic`` (the combined profile,
both tiers), ``--group latency`` (the servo with and without latency compensation),
``--table`` prints the markdown of what is there.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FAST = "export/ssdlite-rcll.onnx"
ACCURATE = "export/fcos-rcll.onnx"


@dataclass(frozen=True)
class Cell:
    group: str
    fault: str  # the table's row label
    level: str
    model: str
    attempts: int
    args: tuple[str, ...] = field(default_factory=tuple)
    methods: tuple[str, ...] = ("vs", "open-loop")

    @property
    def name(self) -> str:
        tier = {"oracle": "oracle", FAST: "fast", ACCURATE: "accurate"}[self.model]
        text = f"{self.fault}-{self.level}".replace("%", "pct").replace("+-", "pm")
        slug = re.sub(r"[^A-Za-z0-9.+-]+", "", text.replace(",", "-"))
        return f"{self.group}/{tier}/{slug}"

    def command(self, out: Path) -> list[str]:
        cmd = ["detservo", "bench", "--model", self.model, "--attempts", str(self.attempts)]
        if len(self.methods) == 1:
            cmd += ["--method", self.methods[0]]
        return [*cmd, *self.args, "--workers", "2", "--out", str(out / self.name)]


def _fault(*pairs: str) -> tuple[str, ...]:
    out: list[str] = []
    for p in pairs:
        out += ["--fault", p]
    return tuple(out)


def geometry_cells(n: int = 50) -> list[Cell]:
    """Faults of the camera's calibration and mount and of the map, oracle detector; each
    level ``a`` is drawn uniformly in [-a, a] per attempt (per axis where several)."""
    rows = [
        ("focal length", [0.01, 0.02, 0.04], "+-{:.0%}", ["camera.focal_rel"]),
        (
            "principal point",
            [2.5, 5.0, 10.0],
            "+-{:g} px",
            ["camera.principal_u_px", "camera.principal_v_px"],
        ),
        ("lens k1 not in the YAML", [0.025, 0.05, 0.1], "+-{:g}", ["camera.k1"]),
        (
            "mount rotation",
            [0.5, 1.0, 2.0],
            "+-{:g} deg",
            [f"camera.mount_{a}_deg" for a in ("roll", "pitch", "yaw")],
        ),
        ("mount offset", [2.5, 5.0, 10.0], "+-{:g} mm", [f"camera.mount_{a}_mm" for a in "xyz"]),
        ("machine position", [0.015, 0.03, 0.06], "+-{:g} m", ["map.machine_xy_m"]),
        ("machine yaw", [1.5, 3.0, 6.0], "+-{:g} deg", ["map.machine_yaw_deg"]),
    ]
    cells = []
    for label, levels, fmt, keys in rows:
        for a in levels:
            args = _fault(*(f"{k}={-a},{a}" for k in keys))
            cells.append(Cell("geometry", label, fmt.format(a), "oracle", n, args))
    for sign in (1, -1):
        cells.append(
            Cell(
                "geometry",
                "mount pitch",
                f"{sign:+d} deg",
                "oracle",
                n,
                _fault(f"camera.mount_pitch_deg={sign}"),
            )
        )
    return cells


def image_cells(n: int = 10) -> list[Cell]:
    """Faults of the frames, the fast tier in the loop (the open loop sees no frame)."""
    rows = [
        ("motion blur", [0.005, 0.010, 0.020], "{:g} s", "image.exposure_s={}"),
        ("exposure gain", [0.15, 0.3, 0.5], "+-{:.0%}", "image.gain={lo},{hi}"),
        ("sensor noise", [2.0, 4.0, 8.0], "{:g} grey levels", "image.noise_sigma={}"),
    ]
    cells = [Cell("image", "none", "-", FAST, n, (), ("vs",))]
    for label, levels, fmt, pattern in rows:
        for a in levels:
            arg = pattern.format(a, lo=round(1 - a, 3), hi=round(1 + a, 3))
            cells.append(Cell("image", label, fmt.format(a), FAST, n, _fault(arg), ("vs",)))
    cells.append(
        Cell(
            "image", "gripper in view", "on", FAST, n, _fault("image.gripper_in_view=true"), ("vs",)
        )
    )
    return cells


def realistic_cells(
    n_fast: int = 100, n_accurate: int = 20, n_pitch: int = 50, n_part: int = 50
) -> list[Cell]:
    """The combined profile for both tiers and the open loop, the ideal robot beside it,
    and the 1 degree pitch error with the fast tier. The accurate tier's latency is its
    own: transport 33 ms + its 75 ms per frame on 2 threads, rounded up to 2 cycles."""
    real = ("--profile", "realistic")
    vs = ("vs",)
    pitch = _fault("camera.mount_pitch_deg=1")
    no_gripper = (*real, "--fault", "image.gripper_in_view=false")
    accurate = (*real, "--latency", "0.132")
    return [
        Cell("realistic", "realistic", "profile", FAST, n_fast, real, vs),
        Cell("realistic", "realistic", "profile", "oracle", 100, real),
        Cell("realistic", "mount pitch", "+1 deg", FAST, n_pitch, pitch, vs),
        Cell("realistic", "realistic", "no gripper in view", FAST, n_part, no_gripper, vs),
        Cell("realistic", "realistic", "profile", ACCURATE, n_accurate, accurate, vs),
        Cell("realistic", "ideal", "profile", "oracle", 100, ("--profile", "ideal")),
        Cell("realistic", "ideal", "profile", FAST, n_fast, ("--profile", "ideal"), vs),
    ]


def latency_cells(n: int = 50) -> list[Cell]:
    """Camera latency with and without the servo's compensation (the servo only: the open
    loop stands still to measure)."""
    cells = [
        Cell("latency", "latency", "0 ms", model, n, (), ("vs",)) for model in ("oracle", FAST)
    ]
    for model, levels in (("oracle", (0.05, 0.1, 0.2)), (FAST, (0.1,))):
        for lat in levels:
            for on in (True, False):
                flag = "--latency-compensation" if on else "--no-latency-compensation"
                level = f"{1e3 * lat:.0f} ms, compensation {'on' if on else 'off'}"
                args = ("--latency", str(lat), flag)
                cells.append(Cell("latency", "latency", level, model, n, args, ("vs",)))
    return cells


GROUPS = {
    "geometry": geometry_cells,
    "image": image_cells,
    "realistic": realistic_cells,
    "latency": latency_cells,
}


def cell_summary(folder: Path) -> dict:
    """Per method: successes, attempts, collisions, mean time (s) of the successes, grasp
    error median and p90 (mm, over the attempts whose grasp was judged)."""
    with open(folder / "attempts.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for m in sorted({r["method"] for r in rows}):
        sel = [r for r in rows if r["method"] == m]
        ok = [r for r in sel if r["success"] == "True"]
        err = [float(r["grasp_error_mm"]) for r in sel if r["grasp_error_mm"] not in ("", "nan")]
        err = [e for e in err if math.isfinite(e)]
        out[m] = {
            "attempts": len(sel),
            "successes": len(ok),
            "collisions": sum(r["collision"] == "True" for r in sel),
            "mean_time_s": float(np.mean([float(r["time_s"]) for r in ok])) if ok else None,
            "grasp_error_mm_median": float(np.median(err)) if err else None,
            "grasp_error_mm_p90": float(np.percentile(err, 90)) if err else None,
        }
    return out


def run_cell(cell: Cell, out: Path, fresh: bool) -> dict:
    folder = out / cell.name
    cmd = cell.command(out)
    if fresh or not (folder / "results.json").exists():
        print("$", " ".join(cmd), flush=True)
        subprocess.run([sys.executable, "-m", "detservo.cli", *cmd[1:]], check=True)
    return {"cell": cell.__dict__ | {"name": cell.name}, "command": " ".join(cmd)} | {
        "methods": cell_summary(folder)
    }


def table(results: list[dict]) -> str:
    def f(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)

    lines = [
        "| fault | level | detector | method | successes | collisions | mean time (s) "
        "| grasp error median / p90 (mm) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        c = r["cell"]
        tier = c["name"].split("/")[1]
        for m, s in r["methods"].items():
            lines.append(
                f"| {c['fault']} | {c['level']} | {tier} | {m} | {s['successes']}/{s['attempts']} "
                f"| {s['collisions']} | {f(s['mean_time_s'])} "
                f"| {f(s['grasp_error_mm_median'])} / {f(s['grasp_error_mm_p90'])} |"
            )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--group", choices=sorted(GROUPS), action="append")
    ap.add_argument("--out", type=Path, default=Path("runs/faults"))
    ap.add_argument("--fresh", action="store_true", help="re-run cells already there")
    ap.add_argument("--table", action="store_true", help="only print what is there")
    args = ap.parse_args()
    groups = args.group or list(GROUPS)
    results = []
    for g in groups:
        for cell in GROUPS[g]():
            if args.table:
                if (args.out / cell.name / "attempts.csv").exists():
                    results.append(
                        {
                            "cell": cell.__dict__ | {"name": cell.name},
                            "command": " ".join(cell.command(args.out)),
                            "methods": cell_summary(args.out / cell.name),
                        }
                    )
                continue
            results.append(run_cell(cell, args.out, args.fresh))
    print(table(results))
    if args.table:
        return
    (args.out / "fault_study.json").write_text(json.dumps(results, indent=2), encoding="utf-8")


if __name__ == "__main__":
    main()
