"""Plots and video of simulator runs.

PNG plots use matplotlib (imported inside the functions; it comes with the ``train``
extra, so a robot install without it skips the plots and says so). The video uses
OpenCV only: an MP4 (``mp4v``) of the camera frames with the detections, the state and
the time drawn on them; with ``.gif`` it writes an animated GIF through Pillow if that
is installed.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from detservo.atomic import atomic_file
from detservo.scene.world import MPS_LENGTH_X, MPS_WIDTH_Y

STATE_COLOURS = {
    "Search": "#9e9e9e",
    "MoveBaseAndGripper": "#1f77b4",
    "FineTuneGripper": "#2ca02c",
    "OpenLoopGrasp": "#ff7f0e",
    "LidarScan": "#8c564b",
    "MoveToApproach": "#17becf",
    "DepthScan": "#e377c2",
    "AlignGripper": "#bcbd22",
    "Done": "#000000",
    "Failed": "#d62728",
}


def _plt():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    return plt


def _savefig(fig, path: Path) -> None:
    """Write ``fig`` as the PNG ``path``, whole or not at all (:func:`atomic_file`)."""
    with atomic_file(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")


def machine_outline(pose) -> np.ndarray:
    x, y, yaw = pose
    a, b = MPS_LENGTH_X / 2, MPS_WIDTH_Y / 2
    c, s = math.cos(yaw), math.sin(yaw)
    pts = np.array([(a, b), (-a, b), (-a, -b), (a, -b), (a, b)])
    return np.c_[x + c * pts[:, 0] - s * pts[:, 1], y + s * pts[:, 0] + c * pts[:, 1]]


def plot_run(result, machine_poses: dict, out_dir: Path) -> list[Path]:
    """trajectory.png (top-down, machines, true and odometry path), errors.png (base and
    gripper errors and the commanded base velocity over time), states.png (timeline)."""
    plt = _plt()
    if plt is None:
        return []
    out_dir = Path(out_dir)
    tr = result.trace
    t = np.array([c.t for c in tr])
    pose = np.array([c.pose for c in tr])
    odom = np.array([c.odom for c in tr])
    paths = []

    fig, ax = plt.subplots(figsize=(7, 6))
    for name, M in machine_poses.items():
        o = machine_outline(M)
        ax.fill(o[:, 0], o[:, 1], color="#cccccc", ec="k")
        ax.text(M[0], M[1], name, ha="center", va="center", fontsize=8)
        ax.arrow(M[0], M[1], 0.25 * math.cos(M[2]), 0.25 * math.sin(M[2]), width=0.01)
    ax.plot(pose[:, 0], pose[:, 1], "-", lw=1.5, label="true")
    ax.plot(odom[:, 0], odom[:, 1], "--", lw=1, label="odometry")
    ax.plot(*pose[0, :2], "go", label="start")
    ax.plot(*pose[-1, :2], "rs", label="end")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{result.task}: {result.outcome} in {result.time_s:.1f} s")
    ax.legend(fontsize=8)
    paths.append(out_dir / "trajectory.png")
    _savefig(fig, paths[-1])
    plt.close(fig)

    be = np.array([c.base_error for c in tr])
    ge = np.array([c.gripper_error for c in tr])
    v = np.array([c.base_velocity for c in tr])
    fig, axs = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for k, lab in enumerate(("x (m)", "y (m)", "yaw (rad)")):
        axs[0].plot(t, be[:, k], label=lab)
    axs[0].set_ylabel("base error (true)")
    axs[0].set_ylim(-0.5, 0.5)
    for k, lab in enumerate(("x", "y", "z")):
        axs[1].plot(t, 1e3 * ge[:, k], label=lab)
    axs[1].set_ylabel("gripper error (mm)")
    axs[1].set_ylim(-100, 100)
    for k, lab in enumerate(("v_x (m/s)", "v_y (m/s)", "omega (rad/s)")):
        axs[2].plot(t, v[:, k], label=lab)
    axs[2].set_ylabel("base command")
    axs[2].set_xlabel("t (s)")
    for a in axs:
        a.legend(fontsize=7, loc="upper right")
        a.grid(alpha=0.3)
    paths.append(out_dir / "errors.png")
    _savefig(fig, paths[-1])
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 1.8))
    segs = []
    for c in tr:
        lab = c.state if c.step is None else f"{c.state}:{c.step}"
        if not segs or segs[-1][0] != lab:
            segs.append([lab, c.t, c.t, c.state])
        segs[-1][2] = c.t
    for _lab, t0, t1, st in segs:
        ax.barh(0, max(t1 - t0, 0.05), left=t0, color=STATE_COLOURS.get(st, "#777777"), ec="w")
    handles = {
        st: plt.Rectangle((0, 0), 1, 1, color=STATE_COLOURS.get(st, "#777")) for *_, st in segs
    }
    ax.legend(
        handles.values(),
        handles.keys(),
        fontsize=7,
        ncol=4,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.5),
    )
    ax.set_yticks([])
    ax.set_xlabel("t (s)")
    ax.set_title("state timeline")
    paths.append(out_dir / "states.png")
    _savefig(fig, paths[-1])
    plt.close(fig)
    return paths


def figure5(vs_rows, ol_rows, path: Path) -> bool:
    """The paper's Figure 5: time per attempt for both methods, sorted by the baseline's
    time; failed attempts drawn as crosses at their time."""
    plt = _plt()
    if plt is None:
        return False
    by = {r["attempt"]: r for r in vs_rows}
    ol = sorted(ol_rows, key=lambda r: r["time_s"])
    x = np.arange(len(ol))
    fig, ax = plt.subplots(figsize=(9, 4))
    for rows, lab, col in (
        (ol, "open loop", "#d62728"),
        ([by.get(r["attempt"]) for r in ol], "visual servoing", "#1f77b4"),
    ):
        ok = np.array([r is not None and r["success"] for r in rows])
        tt = np.array([np.nan if r is None else r["time_s"] for r in rows])
        ax.plot(x[ok], tt[ok], "o", ms=3, color=col, label=f"{lab} ({ok.sum()}/{len(rows)})")
        ax.plot(x[~ok], tt[~ok], "x", ms=6, color=col)
    ax.set_xlabel("attempt (sorted by the open-loop time)")
    ax.set_ylabel("time (s)")
    ax.grid(alpha=0.3)
    ax.legend()
    _savefig(fig, path)
    plt.close(fig)
    return True


def annotate_frame(
    rgb: np.ndarray, dets, out, classes=("workpiece", "conveyor", "slide")
) -> np.ndarray:
    """BGR frame with the detections' boxes and the servo's state, step, time."""
    img = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    cols = [(0, 0, 255), (255, 128, 0), (0, 200, 0)]
    for d in dets:
        box, cid, score = (d.box, d.class_id, d.score) if hasattr(d, "box") else d
        if not np.all(np.isfinite(box)):
            continue
        x0, y0, x1, y1 = (round(float(v)) for v in box)
        c = cols[int(cid) % 3]
        cv2.rectangle(img, (x0, y0), (x1, y1), c, 2)
        name = classes[int(cid)] if 0 <= int(cid) < len(classes) else str(cid)
        cv2.putText(
            img, f"{name} {score:.2f}", (x0, max(12, y0 - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, c, 1
        )
    label = out.state + (f":{out.step}" if out.step else "")
    cv2.rectangle(img, (0, 0), (img.shape[1], 44), (0, 0, 0), -1)
    cv2.putText(
        img,
        f"t={out.t:5.2f}s  {label}",
        (6, 18),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.55,
        (255, 255, 255),
        1,
    )
    cv2.putText(img, out.reason[:80], (6, 37), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (200, 200, 200), 1)
    return img


class VideoSink:
    """Collects annotated frames; :meth:`close` writes ``path`` (.mp4 or .gif)."""

    def __init__(self, path: Path, fps: float, scale: float = 0.5):
        self.path = Path(path)
        self.fps = float(fps)
        self.scale = scale
        self.frames: list[np.ndarray] = []

    def __call__(self, rgb, dets, out) -> None:
        img = annotate_frame(rgb, dets, out)
        if self.scale != 1.0:
            img = cv2.resize(img, None, fx=self.scale, fy=self.scale, interpolation=cv2.INTER_AREA)
        self.frames.append(img)

    def close(self) -> Path | None:
        if not self.frames:
            return None
        if self.path.suffix.lower() == ".gif":
            from PIL import Image

            ims = [Image.fromarray(cv2.cvtColor(f, cv2.COLOR_BGR2RGB)) for f in self.frames]
            ims[0].save(
                self.path,
                save_all=True,
                append_images=ims[1:],
                duration=int(1000 / self.fps),
                loop=0,
            )
            return self.path
        h, w = self.frames[0].shape[:2]
        vw = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h))
        if not vw.isOpened():
            return None
        for f in self.frames:
            vw.write(f)
        vw.release()
        return self.path
