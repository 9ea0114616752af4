"""Triangulation error against analytic ground truth (the error table of docs/SERVO.md).

Ground truth: an object is placed at a known pose in front of a level camera and its
exact image box is computed analytically: for the workpiece (an upright cylinder) the
two silhouette generators (the tangent lines from the camera centre, seen from above)
and the nearest/farthest points of the top and bottom circles, plus the circles
sampled densely; for the conveyor and slide (a vertical rectangle of known yaw) its
four corners. The points are projected with ``cv2.projectPoints`` (no distortion). The
box is then triangulated with each method and compared with the true bottom centre.

With ``--rendered`` the ground truth is the renderer instead (:mod:`detservo.scene`):
the objects as the synthetic world builds them, their label boxes from the rendered
instance buffer (pixel-quantised, partly occluded by the machine's own parts).

Run: ``python studies/triangulation_study.py [--rendered] [--json] [--draws N]
[--seed S]``.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass

import cv2
import numpy as np

from detservo.errors import DetservoError
from detservo.geometry.triangulate import triangulate

#: The paper-era gripper camera (the robot configuration of the paper's time): 640 x 480,
#: no distortion.
K_PAPER = np.array([[618.43, 0.0, 312.16], [0.0, 618.43, 235.06], [0.0, 0.0, 1.0]])
IMAGE_SIZE = (640, 480)


@dataclass(frozen=True)
class StudyObject:
    name: str
    shape: str  # "cylinder" | "face"
    width: float
    height: float
    depth: float = 0.0  # a face given depth is a 3D box behind it (the scene's labels)


#: Sizes: the workpiece's as in the shipped rcll.yaml; the faces' heights are detservo's choice
#: (the box height of the belt end and of the slide front; only "exact" uses them).
OBJECTS = (
    StudyObject("workpiece", "cylinder", 0.040, 0.025),
    StudyObject("conveyor", "face", 0.030, 0.020),
    StudyObject("slide", "face", 0.0585, 0.020),
    # the scene's conveyor label is a 0.03 m deep box, not a flat face: model error
    StudyObject("conveyor (3D label box)", "face", 0.030, 0.020, depth=0.030),
)


def _project(points_camera: np.ndarray, K: np.ndarray) -> np.ndarray:
    pts = np.ascontiguousarray(points_camera, dtype=np.float64).reshape(-1, 1, 3)
    uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), np.asarray(K, float), None)
    return uv.reshape(-1, 2)


def cylinder_points(bottom_centre: np.ndarray, diameter: float, height: float, n: int = 720):
    """Silhouette-defining points of an upright cylinder in a level camera's frame.

    ``bottom_centre`` (x, y, z) in the camera optical frame (y down): the axis runs from
    it to ``bottom_centre - (0, height, 0)``. Seen from above the cross-section is the
    circle of radius r about (x, z); its tangents from the camera centre touch it at
    bearing ``atan2(x, z) +/- asin(r / D)``, ``D = hypot(x, z)``, at range ``sqrt(D^2 - r^2)``.
    """
    X, Y, Z = (float(v) for v in bottom_centre)
    r = 0.5 * diameter
    D = math.hypot(X, Z)
    if r >= D:
        raise DetservoError("camera inside the cylinder")
    beta = math.asin(r / D)
    theta = math.atan2(X, Z)
    rng = math.sqrt(D * D - r * r)
    tangent_xz = [
        (rng * math.sin(theta + s * beta), rng * math.cos(theta + s * beta)) for s in (-1, 1)
    ]
    phi = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    ring = np.stack([X + r * np.cos(phi), np.zeros(n), Z + r * np.sin(phi)], axis=1)
    pts = []
    for y in (Y, Y - height):
        pts.extend([(tx, y, tz) for tx, tz in tangent_xz])
        pts.extend([(X, y, Z - r), (X, y, Z + r)])
        pts.append(ring + np.array([0.0, y, 0.0]))
    return np.vstack([np.atleast_2d(np.asarray(p, dtype=np.float64)) for p in pts])


def face_points(
    bottom_centre: np.ndarray, width: float, height: float, alpha: float, depth: float = 0.0
):
    """The corners of a vertical w x h rectangle, bottom edge centred at ``bottom_centre``,
    running along ``(cos alpha, 0, -sin alpha)`` in the camera frame; with ``depth`` > 0
    also the corners of the box extending ``depth`` behind it (along the inward normal
    ``(sin alpha, 0, cos alpha)``)."""
    c = np.asarray(bottom_centre, dtype=np.float64)
    e = np.array([math.cos(alpha), 0.0, -math.sin(alpha)])
    n = np.array([math.sin(alpha), 0.0, math.cos(alpha)])
    up = np.array([0.0, -height, 0.0])
    front = [
        c - 0.5 * width * e,
        c + 0.5 * width * e,
        c - 0.5 * width * e + up,
        c + 0.5 * width * e + up,
    ]
    if depth > 0:
        front += [p + depth * n for p in front]
    return np.array(front)


def box_of(points_camera: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The tight xyxy pixel box of the projected points."""
    uv = _project(points_camera, K)
    return np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])


def ground_truth_box(obj: StudyObject, bottom_centre, alpha: float, K=K_PAPER) -> np.ndarray:
    if obj.shape == "cylinder":
        return box_of(cylinder_points(bottom_centre, obj.width, obj.height), K)
    return box_of(face_points(bottom_centre, obj.width, obj.height, alpha, obj.depth), K)


#: Distance bands (m) of the per-distance medians.
BANDS = ((0.15, 0.3), (0.45, 0.6), (0.8, 1.2))


def run_study(draws: int = 20, seed: int = 0, noises=(0.0, 2.0)) -> list[dict]:
    """Errors over the grid: distance 0.15-1.2 m (horizontal, camera to the object's
    axis / face centre), bearing up to 30 deg, face yaw up to 30 deg, camera 0.0355 m
    (the robot's camera over the belt) or 0.10 m above the support; Gaussian box noise
    of sigma 0 and 2 px on every coordinate. Poses whose box leaves the 640 x 480 image
    are skipped (counted). Returns one row per (object, method, noise)."""
    rng = np.random.default_rng(seed)
    distances = (0.15, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0, 1.2)
    bearings = np.radians([-30, -20, -10, 0, 10, 20, 30])
    yaws = np.radians([-30, -15, 0, 15, 30])
    drops = (0.0355, 0.10)
    W, H = IMAGE_SIZE
    rows = []
    for obj in OBJECTS:
        cases = []
        skipped = 0
        for d in distances:
            for b in bearings:
                for drop in drops:
                    for yaw in yaws if obj.shape == "face" else (None,):
                        front = np.array([d * math.sin(b), drop, d * math.cos(b)])
                        alpha = float(b if yaw is None else yaw)
                        box = ground_truth_box(obj, front, alpha)
                        # the true bottom centre (behind the front edge for a deep box)
                        n = np.array([math.sin(alpha), 0.0, math.cos(alpha)])
                        truth = front + 0.5 * obj.depth * n
                        if box[0] < 0 or box[1] < 0 or box[2] > W - 1 or box[3] > H - 1:
                            skipped += 1
                            continue
                        cases.append((truth, box, None if yaw is None else float(yaw), d))
        rows.extend(score_cases(obj, cases, skipped, noises, draws, rng))
    return rows


def score_cases(obj: StudyObject, cases, skipped: int, noises, draws: int, rng) -> list[dict]:
    """Triangulate every case ``(truth, box, alpha or None, distance)`` with each method,
    with Gaussian noise of each sigma added to the box (``draws`` draws when sigma > 0),
    and summarise the 3D errors (mm). One row per (method, noise)."""
    rows = []
    variants = [("paper", None), ("exact", None)]
    if obj.shape == "cylinder":
        variants.append(("paper, alpha=0", 0.0))
    for noise in noises:
        noise_draws = [
            rng.normal(0.0, noise, size=(len(cases), 4)) for _ in range(draws if noise > 0 else 1)
        ]
        for label, alpha_override in variants:
            method = "paper" if label.startswith("paper") else "exact"
            errs = []
            for nd in noise_draws:
                for (truth, box, yaw, _d), n in zip(cases, nd, strict=True):
                    alpha = alpha_override if alpha_override is not None else yaw
                    try:
                        p = triangulate(
                            np.asarray(box, dtype=np.float64) + n,
                            K_PAPER,
                            obj.width,
                            obj.height,
                            method=method,
                            alpha=alpha,
                            shape=obj.shape,
                            # as the tracker does: top edge for the workpiece only
                            use_top_edge=obj.shape == "cylinder",
                            depth=obj.depth,
                        )
                    except DetservoError:
                        errs.append(np.full(3, np.nan))
                        continue
                    errs.append(p - truth)
            e = np.asarray(errs)
            dist = np.tile([c[3] for c in cases], len(noise_draws))
            ok = np.all(np.isfinite(e), axis=1)
            e, dist = e[ok], dist[ok]
            norm = np.linalg.norm(e, axis=1)
            bands = {}
            for lo, hi in BANDS:
                sel = norm[(dist >= lo) & (dist <= hi)]
                bands[f"{lo:g}-{hi:g} m"] = 1e3 * float(np.median(sel)) if sel.size else math.nan
            rows.append(
                {
                    "object": obj.name,
                    "method": label,
                    "noise_px": noise,
                    "poses": len(cases),
                    "skipped": skipped,
                    "failed": int((~ok).sum()),
                    "median_mm": 1e3 * float(np.median(norm)),
                    "p95_mm": 1e3 * float(np.percentile(norm, 95)),
                    "max_mm": 1e3 * float(norm.max()),
                    "median_abs_x_mm": 1e3 * float(np.median(np.abs(e[:, 0]))),
                    "median_abs_y_mm": 1e3 * float(np.median(np.abs(e[:, 1]))),
                    "median_abs_z_mm": 1e3 * float(np.median(np.abs(e[:, 2]))),
                    "median_mm_by_distance": bands,
                }
            )
    return rows


def level_camera_pose(eye, yaw: float) -> np.ndarray:
    """``T_world_camera`` of a level camera at ``eye`` looking along world yaw ``yaw``:
    optical z = (cos yaw, sin yaw, 0), x (right) = (sin yaw, -cos yaw, 0), y = -z_world."""
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([(s, -c, 0.0), (0.0, 0.0, -1.0), (c, s, 0.0)])
    T[:3, 3] = eye
    return T


def rendered_cases(
    kind: str,
    min_visibility: float = 0.9,
    distances=None,
    bearings_deg=None,
    yaws_deg=None,
    drops=(0.0305, 0.10),
):
    """Render the grid with :mod:`detservo.scene` and return (object, cases, skipped).

    ``kind``: "workpiece" (a red base alone at z = 0.90 m), "conveyor" (the input belt
    end of a ring station at the origin) or "slide" (its slide front). The camera is
    level, ``drop`` above the object's bottom (0.0305 m is the robot's camera over a
    workpiece on the belt), at horizontal distance d from the workpiece axis / the
    face's front-edge middle, at the bearing and (faces) relative yaw of the grid. The
    truth is the object's ``T_world_object`` (bottom-face centre) in the camera frame
    (for the slide, seen as a flat face, its front edge's middle); the box is the
    renderer's label box. Views where the label is missing, truncated
    or less than ``min_visibility`` visible are skipped (counted)."""
    from detservo.geometry.camera import paper_camera
    from detservo.geometry.transforms import make_T
    from detservo.scene import World, add_machine, add_workpiece, compute_labels, render

    distances = distances or (0.15, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0, 1.2)
    bearings = np.radians(bearings_deg or [-30, -20, -10, 0, 10, 20, 30])
    world = World()
    if kind == "workpiece":
        target = add_workpiece(world, make_T(t=(0.0, 0.0, 0.90)))
        obj = OBJECTS[0]
        yaws = [None]
    else:
        add_machine(world, "RS", "RS", 0.0, 0.0, 0.0)
        target = next(
            o
            for o in world.objects.values()
            if o.name == ("RS:input" if kind == "conveyor" else "RS:slide")
        )
        depth, width, height = target.size
        # the slide's walls (as tall as its front and flush with it) hide the label's
        # sides: it is seen as a flat face, so it is triangulated as one and its truth is
        # the front edge's middle; the belt end shows its sides: a box of its depth
        seen_depth = depth if kind == "conveyor" else 0.0
        obj = StudyObject(f"{kind} (rendered label box)", "face", width, height, seen_depth)
        yaws = np.radians(yaws_deg or [-30, -15, 0, 15, 30])
    bottom = target.T_world_object[:3, 3].copy()
    n_yaw = math.pi  # into the input face of a machine at yaw 0 (its facing is +x)
    if kind != "workpiece":
        front = bottom + 0.5 * target.size[0] * np.array([1.0, 0.0, 0.0])
        if kind == "slide":
            bottom = front
    else:
        front = bottom
    cases, skipped = [], 0
    for d in distances:
        for b in bearings:
            for drop in drops:
                for yaw in yaws:
                    psi = n_yaw + (0.0 if yaw is None else float(yaw))
                    eye = np.array(
                        [
                            front[0] - d * math.cos(psi - b),
                            front[1] - d * math.sin(psi - b),
                            bottom[2] + drop,
                        ]
                    )
                    cam = paper_camera(level_camera_pose(eye, psi))
                    labels = compute_labels(render(world, cam), world)
                    lab = next((x for x in labels if x.instance == target.instance), None)
                    if lab is None or lab.truncated or lab.visibility < min_visibility:
                        skipped += 1
                        continue
                    truth = (cam.T_camera_world @ np.append(bottom, 1.0))[:3]
                    cases.append((truth, lab.box, None if yaw is None else float(yaw), d))
    return obj, cases, skipped


def run_rendered_study(draws: int = 20, seed: int = 0, noises=(0.0, 2.0), **grid) -> list[dict]:
    """The same errors against the renderer's label boxes (see :func:`rendered_cases`)."""
    rng = np.random.default_rng(seed)
    rows = []
    for kind in ("workpiece", "conveyor", "slide"):
        obj, cases, skipped = rendered_cases(kind, **grid)
        rows.extend(score_cases(obj, cases, skipped, noises, draws, rng))
    return rows


def markdown_table(rows: list[dict]) -> str:
    bands = [f"{lo:g}-{hi:g} m" for lo, hi in BANDS]
    head = (
        "| object | method | noise px | poses | median mm | p95 mm | max mm "
        "| med abs x / y / z mm | "
        + " | ".join(f"median {b}" for b in bands)
        + " |\n"
        + "|---" * (8 + len(bands))
        + "|"
    )
    lines = [head]
    for r in rows:
        lines.append(
            f"| {r['object']} | {r['method']} | {r['noise_px']:g} | {r['poses']} "
            f"| {r['median_mm']:.2f} | {r['p95_mm']:.2f} | {r['max_mm']:.2f} "
            f"| {r['median_abs_x_mm']:.2f} / {r['median_abs_y_mm']:.2f} / "
            f"{r['median_abs_z_mm']:.2f} | "
            + " | ".join(f"{r['median_mm_by_distance'][b]:.1f}" for b in bands)
            + " |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--rendered", action="store_true", help="ground truth from the renderer")
    ap.add_argument("--min-visibility", type=float, default=0.9, help="rendered: skip below")
    args = ap.parse_args(argv)
    if args.rendered:
        rows = run_rendered_study(
            draws=args.draws, seed=args.seed, min_visibility=args.min_visibility
        )
    else:
        rows = run_study(draws=args.draws, seed=args.seed)
    print(json.dumps({"rows": rows}, indent=2) if args.json else markdown_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
