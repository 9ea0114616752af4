"""``detservo data stats``: per class and split, images, instances, box sizes and aspects.

Box size is sqrt(w * h) in pixels; aspect is w / h. The plot shows their
histograms per class, one colour per split (log-spaced bins).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from detservo.atomic import atomic_file
from detservo.datasets.canonical import Dataset


def dataset_stats(dataset: Dataset) -> dict:
    """Nested dict ``{split: {class: {...}}}`` plus per-split image counts (JSON-ready)."""
    out: dict = {"classes": dataset.class_names, "splits": {}}
    for split_name, split in dataset.splits.items():
        per_class: dict = {}
        by_class: dict[int, list] = {c: [] for c in range(len(dataset.class_names))}
        images_with: dict[int, set] = {c: set() for c in by_class}
        for a in split.annotations:
            c = a["category_id"]
            if c in by_class:
                by_class[c].append(a["bbox"])
                images_with[c].add(a["image_id"])
        for c, name in enumerate(dataset.class_names):
            b = np.asarray(by_class[c], dtype=np.float64).reshape(-1, 4)
            size = np.sqrt(b[:, 2] * b[:, 3])
            aspect = b[:, 2] / np.where(b[:, 3] > 0, b[:, 3], np.nan)
            per_class[name] = {
                "images": len(images_with[c]),
                "instances": len(b),
                "size_px": _summary(size),
                "aspect": _summary(aspect),
                "_size": size.tolist(),
                "_aspect": aspect.tolist(),
            }
        empty = sum(1 for r in split.images if not split.annotations_of(r["id"]))
        out["splits"][split_name] = {
            "images": len(split),
            "empty_images": empty,
            "classes": per_class,
        }
    return out


def _summary(values: np.ndarray) -> dict:
    if len(values) == 0:
        return {"min": None, "median": None, "max": None}
    return {
        "min": round(float(np.min(values)), 3),
        "median": round(float(np.median(values)), 3),
        "max": round(float(np.max(values)), 3),
    }


def strip_raw(stats: dict) -> dict:
    """The stats without the raw per-box lists (for printing and JSON)."""
    clean = {"classes": stats["classes"], "splits": {}}
    for s, v in stats["splits"].items():
        classes = {
            c: {k: x for k, x in d.items() if not k.startswith("_")}
            for c, d in v["classes"].items()
        }
        clean["splits"][s] = {**v, "classes": classes}
    return clean


def plot_stats(stats: dict, out: str | Path) -> Path:
    """Histograms of box size and aspect per class, one colour per split, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, NullFormatter

    classes = stats["classes"]
    fig, axes = plt.subplots(2, len(classes), figsize=(4 * len(classes), 6.5), squeeze=False)
    for col, name in enumerate(classes):
        for row, (key, label) in enumerate(
            (("_size", "box size sqrt(w h) [px]"), ("_aspect", "aspect w / h"))
        ):
            ax = axes[row][col]
            values_all = [np.asarray(s["classes"][name][key]) for s in stats["splits"].values()]
            flat = (
                np.concatenate([v for v in values_all if len(v)])
                if any(len(v) for v in values_all)
                else np.array([])
            )
            flat = flat[np.isfinite(flat) & (flat > 0)]
            if len(flat):
                lo, hi = flat.min(), flat.max()
                bins = np.geomspace(lo * 0.95, hi * 1.05 + 1e-9, 30)
                for split_name, v in zip(stats["splits"], values_all, strict=True):
                    v = v[np.isfinite(v) & (v > 0)]
                    if len(v):
                        ax.hist(v, bins=bins, alpha=0.55, label=f"{split_name} ({len(v)})")
                ax.set_xscale("log")
                ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
                ax.xaxis.set_minor_formatter(NullFormatter())
                ax.legend(fontsize=8)
            ax.set_xlabel(label)
            if row == 0:
                ax.set_title(name)
            if col == 0:
                ax.set_ylabel("instances")
    fig.tight_layout()
    out = Path(out)
    with atomic_file(out) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return out
