"""Letterbox geometry: a frame of another aspect than the model's input, padded instead of
stretched. numpy only (the robot-side runtime and the training transform share it).

A frame of H0 x W0 pixels and an input of H x W: the frame is padded at its bottom or its
right, with grey (0.5 of full scale), to the smallest size of the input's aspect that holds
it, (H1, W1) = (max(H0, ceil(W0 H / W)), max(W0, ceil(H0 W / H))), and that is resized to
W x H. Both axes then scale by about the same s = W / W1 = H / H1 (within one frame pixel),
so a box keeps its shape, and a box at input pixels (x, y) lies at frame pixels
(x W1 / W, y H1 / H): the top-left corner does not move.
"""

from __future__ import annotations

GREY = 0.5
"""The padding's value as a fraction of full scale (127.5 of 255)."""


def padded_size(frame_h: int, frame_w: int, input_h: int, input_w: int) -> tuple[int, int]:
    """(H1, W1): the frame padded at the bottom or right to the input's aspect (module doc)."""
    h1 = max(frame_h, -(-frame_w * input_h // input_w))
    w1 = max(frame_w, -(-frame_h * input_w // input_h))
    return h1, w1
