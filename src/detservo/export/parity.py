"""Parity between the torch model and its ONNX export on sample frames.

Two detection lists agree when every detection of one has a partner in the other
with the same class, every box coordinate within ``box_tol`` pixels (frame pixels)
and the score within ``score_tol``. Detections whose score lies within
``score_tol`` of the score floor (or of the last kept score when the per-image cap
is reached) may be present on one side only: rounding moves them across the edge.
So may detections in an exact tie (another detection of the same class and list
within 1e-6 in score): which of several equal-score boxes NMS keeps is arbitrary.
For the raw graphs (``ssd-raw``, ``points-raw``) the raw outputs (every anchor's or
point's box and scores) are compared as well, which ties cannot blur.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detservo.errors import DetservoError
from detservo.export.runtime import RawDetections

BOX_TOL = 1.0
SCORE_TOL = 1e-3


@dataclass
class ParityResult:
    images: int
    compared: int  # detections matched across the two
    max_box_diff: float
    max_score_diff: float

    def to_json(self) -> dict:
        return {
            "images": self.images,
            "detections_compared": self.compared,
            "max_box_diff_px": self.max_box_diff,
            "max_score_diff": self.max_score_diff,
            "box_tol_px": BOX_TOL,
            "score_tol": SCORE_TOL,
        }


class ParityError(DetservoError):
    pass


TIE = 1e-6


def _unmatched_ok(d: RawDetections, i: int, floor: float, cap_edge: float | None) -> bool:
    score = float(d.scores[i])
    if score <= floor + SCORE_TOL:
        return True
    if cap_edge is not None and score <= cap_edge + SCORE_TOL:
        return True
    tied = (d.class_ids == d.class_ids[i]) & (np.abs(d.scores - score) <= TIE)
    return int(tied.sum()) > 1


def raw_difference(a: list[np.ndarray], b: list[np.ndarray]) -> tuple[float, float]:
    """Largest |difference| of two raw graph outputs: boxes (A, 4) in input pixels,
    scores (A, C) (A anchors or points)."""
    return float(np.abs(a[0] - b[0]).max()), float(np.abs(a[1] - b[1]).max())


def compare_raw(a: list[np.ndarray], b: list[np.ndarray], where: str) -> tuple[float, float]:
    """Raw graph outputs (boxes (A, 4) input pixels, scores (A, C)) within the tolerances."""
    box, score = raw_difference(a, b)
    if box > BOX_TOL or score > SCORE_TOL:
        raise ParityError(
            f"parity failed: raw graph outputs differ by {box:.3g} px / {score:.3g} in score",
            where=where,
        )
    return box, score


def compare_detections(
    a: RawDetections, b: RawDetections, floor: float, cap: int, where: str
) -> tuple[int, float, float]:
    """Match a to b one to one (greedy, by score); raise ParityError on any real difference."""
    used = np.zeros(len(b), bool)
    n = 0
    max_box = max_score = 0.0
    edge_a = float(a.scores.min()) if len(a) >= cap else None
    edge_b = float(b.scores.min()) if len(b) >= cap else None
    for i in np.argsort(-a.scores, kind="stable"):
        ok = (
            (~used)
            & (b.class_ids == a.class_ids[i])
            & (np.abs(b.boxes - a.boxes[i]).max(axis=1, initial=0) <= BOX_TOL)
            & (np.abs(b.scores - a.scores[i]) <= SCORE_TOL)
        )
        if ok.any():
            j = int(np.flatnonzero(ok)[np.argmin(np.abs(b.scores[ok] - a.scores[i]))])
            used[j] = True
            n += 1
            max_box = max(max_box, float(np.abs(b.boxes[j] - a.boxes[i]).max()))
            max_score = max(max_score, abs(float(b.scores[j] - a.scores[i])))
        elif not _unmatched_ok(a, int(i), floor, edge_a):
            raise ParityError(
                f"parity failed: torch detection class {int(a.class_ids[i])} score "
                f"{a.scores[i]:.4f} box {np.round(a.boxes[i], 2).tolist()} has no ONNX match "
                f"(same class, box within {BOX_TOL} px, score within {SCORE_TOL})",
                where=where,
            )
    for j in np.flatnonzero(~used):
        if not _unmatched_ok(b, int(j), floor, edge_b):
            raise ParityError(
                f"parity failed: ONNX detection class {int(b.class_ids[j])} score "
                f"{b.scores[j]:.4f} box {np.round(b.boxes[j], 2).tolist()} has no torch match",
                where=where,
            )
    return n, max_box, max_score
