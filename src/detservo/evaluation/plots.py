"""PNG figures of an evaluation: precision-recall curves per class, the confusion matrix."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from detservo.atomic import atomic_file


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_pr_curves(
    curves: dict[str, tuple[np.ndarray, np.ndarray, float]], title: str, path: Path
) -> None:
    """``curves``: class -> (precision, recall, AP) along the score order (darknet matches)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 5), dpi=100)
    for name, (p, r, ap) in curves.items():
        if len(p):
            ax.plot(np.concatenate([[0], r]), np.concatenate([[1], p]), label=f"{name} AP {ap:.3f}")
        else:
            ax.plot([], [], label=f"{name} (no detections)")
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left")
    fig.tight_layout()
    with atomic_file(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def plot_confusion(matrix: np.ndarray, names: list[str], title: str, path: Path) -> None:
    plt = _plt()
    rows = [*names, "background"]
    cols = [*names, "missed"]
    fig, ax = plt.subplots(figsize=(1.2 * len(cols) + 2, 1.0 * len(rows) + 1.5), dpi=100)
    ax.imshow(matrix, cmap="Blues")
    ax.set_xticks(range(len(cols)), cols, rotation=30, ha="right")
    ax.set_yticks(range(len(rows)), rows)
    ax.set_xlabel("predicted")
    ax.set_ylabel("ground truth")
    top = matrix.max() if matrix.size else 0
    for i in range(matrix.shape[0]):
        for j in range(matrix.shape[1]):
            ax.text(
                j,
                i,
                str(matrix[i, j]),
                ha="center",
                va="center",
                color="white" if top and matrix[i, j] > top / 2 else "black",
            )
    ax.set_title(title)
    fig.tight_layout()
    with atomic_file(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
