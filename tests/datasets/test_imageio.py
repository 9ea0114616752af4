import struct
import zlib

import cv2
import numpy as np
import pytest

from detservo.datasets.imageio import decode_rgb, header_size
from detservo.errors import DetservoError


def png_bytes(array: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", array)
    assert ok
    return buf.tobytes()


def fake_png_header(width: int, height: int) -> bytes:
    """A PNG whose IHDR declares width x height but that holds no pixel data."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunk = (
        struct.pack(">I", len(ihdr))
        + b"IHDR"
        + ihdr
        + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    )
    iend = struct.pack(">I", 0) + b"IEND" + struct.pack(">I", zlib.crc32(b"IEND"))
    return b"\x89PNG\r\n\x1a\n" + chunk + iend


def test_header_sizes_match_opencv():
    rgb = np.random.default_rng(0).integers(0, 255, (37, 53, 3), dtype=np.uint8)
    for ext in (".png", ".jpg", ".bmp", ".webp"):
        ok, buf = cv2.imencode(ext, rgb)
        assert ok
        _fmt, w, h = header_size(buf.tobytes())
        assert (w, h) == (53, 37), ext


def test_conversions_to_rgb():
    rng = np.random.default_rng(1)
    gray16 = rng.integers(0, 65535, (10, 12), dtype=np.uint16)
    rgb, info = decode_rgb(png_bytes(gray16))
    assert rgb.shape == (10, 12, 3) and rgb.dtype == np.uint8
    assert set(info.conversions) == {"16-bit", "grayscale"}
    expected = np.round(gray16.astype(np.float64) * 255 / 65535).astype(np.uint8)
    assert np.array_equal(rgb[..., 0], expected) and np.array_equal(rgb[..., 2], expected)

    bgra = rng.integers(0, 255, (8, 9, 4), dtype=np.uint8)
    rgb, info = decode_rgb(png_bytes(bgra))
    assert info.conversions == ("alpha",)
    assert np.array_equal(rgb, bgra[..., [2, 1, 0]])


def test_huge_header_refused_before_decoding():
    with pytest.raises(DetservoError, match="30000 x 30000 pixels, over the limit"):
        decode_rgb(fake_png_header(30000, 30000), "big.png")


def test_truncated_and_corrupt_jpeg():
    rgb = np.random.default_rng(2).integers(0, 255, (64, 64, 3), dtype=np.uint8)
    _ok, buf = cv2.imencode(".jpg", rgb)
    data = buf.tobytes()
    with pytest.raises(DetservoError, match="truncated JPEG"):
        decode_rgb(data[: len(data) // 2], "t.jpg")
    with pytest.raises(DetservoError, match="corrupt JPEG"):
        decode_rgb(b"\xff\xd8" + bytes(range(256)) * 4 + b"\xff\xd9", "c.jpg")
    with pytest.raises(DetservoError, match="not an image"):
        decode_rgb(b"hello world", "x.jpg")
