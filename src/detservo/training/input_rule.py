"""The input rule: an input at which the median object stays within the finest level's reach.

An anchor-free detector (the distribution-edge detector, FCOS) assigns a box to points
inside it; its finest level has a point every ``s`` input pixels. A box whose side is under
about 2 s holds one or two of them: the assignment has one positive at best, and the tiny
boxes of the RCLL renders (under 16 px at 8) score 0.22
against 0.90 for the small ones (docs/RESULTS.md, Table 1 by size). The rule: the median
training box, measured as sqrt(w h) in input pixels, is at least ``2 s``:

    m * k >= 2 s,

with m the median sqrt(w h) in frame pixels and k the resize's scale, which keeps the
aspect: k = min(S / min(h, w), (4 S / 3) / max(h, w)) at input_size S. The smallest
input_size that meets it is the cheapest that does. (SSD matches boxes to anchors by IoU,
not to points inside them; the rule is not stated for it.)
"""

from __future__ import annotations

import numpy as np

REACH = 2.0
"""The median box's side in finest strides that the rule asks for."""

FINEST_STRIDE = {
    "dfl_mobilenet_v3_large_pan": 8,
    "fcos_mobilenet_v3_large_fpn": 8,
    "fcoslite_mobilenet_v3_large_fpn": 8,
    "fcos_resnet50_fpn": 8,
}
"""Input pixels per point of each anchor-free model's finest level (P3)."""


def resize_scale(recipe, frame_h, frame_w, input_size: int | None = None):
    """k of the module docstring on h x w frames (numbers or arrays) at input_size (None:
    the recipe's)."""
    size = recipe.input_size if input_size is None else input_size
    short, long = np.minimum(frame_h, frame_w), np.maximum(frame_h, frame_w)
    return np.minimum(size / short, (4 * size / 3) / long)


def input_rule_note(recipe, split) -> str | None:
    """One line on the recipe's input against the rule for ``split``'s boxes and frames
    (None for a model of no known stride or a split without boxes)."""
    stride = FINEST_STRIDE.get(recipe.model)
    if stride is None or not len(split):
        return None
    sides, heights, widths = [], [], []
    for rec in split.images:
        boxes = [a["bbox"] for a in split.annotations_of(rec["id"])]
        if boxes:
            b = np.asarray(boxes, float)
            sides.append(np.sqrt(b[:, 2] * b[:, 3]))
            heights += [rec["height"]] * len(b)
            widths += [rec["width"]] * len(b)
    if not sides:
        return None
    side, heights, widths = np.concatenate(sides), np.array(heights), np.array(widths)

    def median_at(size: int) -> float:
        return float(np.median(side * resize_scale(recipe, heights, widths, size)))

    need = REACH * stride
    median = median_at(recipe.input_size)
    line = (
        f"median box {median:.1f} px at input_size {recipe.input_size} (finest stride "
        f"{stride}; the input rule asks >= {need:.0f} px)"
    )
    if median >= need:
        return line
    for size in range(recipe.input_size + 32, 4097, 32):
        if median_at(size) >= need:
            return f"{line}: below it; input_size {size} meets it"
    return f"{line}: below it at every input_size"
