"""Frame dithering (servo.dither, VisualServo.detect): the shift is OpenCV's, the boxes
come back to the frame's pixels, and only FineTune frames are shifted, in the pattern."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
import yaml

from detservo.errors import ConfigError
from detservo.servo.api import VisualServo
from detservo.servo.dither import DITHER_PATTERN, dither_offset, shift_frame, unshift_detections
from detservo.servo.robot import ROBOTS_DIR, load_robot
from detservo.servo.sequencing import State
from detservo.servo.tracking import Detection

C_BS = (-1.5, 1.475, 0.0)
BOX = (200, 150, 260, 230)  # x1 y1 x2 y2 of the bright block, pixel edges


def block_frame() -> np.ndarray:
    rng = np.random.default_rng(3)
    f = rng.integers(0, 100, (480, 640, 3), dtype=np.uint8)
    x1, y1, x2, y2 = BOX
    f[y1:y2, x1:x2] = 255
    return f


class BlockDetector:
    """Finds the bright block: the box of the pixels at 255 (translation-equivariant)."""

    def __init__(self):
        self.seen: list[tuple[int, int]] = []

    def __call__(self, frame):
        ys, xs = np.nonzero(frame[..., 0] == 255)
        self.seen.append((int(xs.min()), int(ys.min())))
        return [((xs.min(), ys.min(), xs.max() + 1, ys.max() + 1), 0, 0.9)]


@pytest.mark.parametrize("dx, dy", [(8, 0), (-8, 0), (0, 8), (0, -8), (5, -3), (-17, 11)])
def test_shift_frame_is_opencvs_integer_translation_with_replicated_edges(dx, dy):
    f = block_frame()
    M = np.float32([[1, 0, dx], [0, 1, dy]])
    ref = cv2.warpAffine(f, M, (640, 480), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    out = shift_frame(f, dx, dy)
    assert out.shape == f.shape and out.dtype == f.dtype
    np.testing.assert_array_equal(out, ref)


def test_shift_frame_refuses_a_shift_larger_than_the_frame():
    with pytest.raises(ValueError, match="does not fit"):
        shift_frame(block_frame(), 640, 0)


def test_unshifted_boxes_of_a_shifted_frame_are_the_frames_own():
    f, det = block_frame(), BlockDetector()
    for dx, dy in [(8, 0), (0, -8), (-13, 7)]:
        (d,) = unshift_detections(det(shift_frame(f, dx, dy)), dx, dy)
        assert d == Detection(tuple(float(v) for v in BOX), 0, 0.9)
        assert det.seen[-1] == (BOX[0] + dx, BOX[1] + dy)  # the detector saw it moved


def servo_with(dither_px: int, detector) -> VisualServo:
    robot = load_robot()
    robot = dataclasses.replace(
        robot, tracking=dataclasses.replace(robot.tracking, dither_px=dither_px)
    )
    sv = VisualServo(robot, detector=detector)
    sv.start("pick:C-BS:output", C_BS, 0.0)
    return sv


def test_fine_tune_frames_follow_the_pattern_and_give_the_unshifted_boxes():
    f, det = block_frame(), BlockDetector()
    sv = servo_with(8, det)
    for state in (State.SEARCH, State.MOVE):  # the base moves: frames go in as they are
        sv.seq.state = state
        assert sv.detect(f)[0].box == BOX
        assert det.seen[-1] == BOX[:2]
    sv.seq.state = State.FINE_TUNE
    n = 2 * len(DITHER_PATTERN) + 1
    boxes = [sv.detect(f)[0].box for _ in range(n)]
    assert boxes == [BOX] * n
    offsets = [(x - BOX[0], y - BOX[1]) for x, y in det.seen[-n:]]
    assert offsets == [(8 * ox, 8 * oy) for ox, oy in (DITHER_PATTERN * 3)[:n]]
    assert len(set(offsets)) == len(DITHER_PATTERN) == 5


def test_no_dither_leaves_fine_tune_frames_alone():
    f, det = block_frame(), BlockDetector()
    sv = servo_with(0, det)
    sv.seq.state = State.FINE_TUNE
    for _ in range(5):
        assert sv.detect(f)[0].box == BOX
    assert det.seen == [BOX[:2]] * 5


def test_dither_offset_cycles_and_scales():
    assert [dither_offset(k, 6) for k in range(6)] == [
        (0, 0),
        (6, 0),
        (-6, 0),
        (0, 6),
        (0, -6),
        (0, 0),
    ]


@pytest.mark.parametrize("bad", [-1, 64, 2.5])
def test_robot_file_refuses_a_bad_dither(bad):
    spec = yaml.safe_load(ROBOTS_DIR.joinpath("robotino.yaml").read_text())
    spec["tracking"]["dither_px"] = bad
    with pytest.raises(ConfigError, match="dither_px"):
        load_robot(spec)
