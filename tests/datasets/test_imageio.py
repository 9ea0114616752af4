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


def toy_jpeg() -> bytes:
    """A 160 x 120 JPEG of a gradient with noise (entropy-coded data of some length)."""
    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[0:120, 0:160]
    img = np.clip(np.stack([xx, yy, xx + yy], axis=2) + rng.normal(0, 20, (120, 160, 3)), 0, 255)
    _ok, buf = cv2.imencode(".jpg", img.astype(np.uint8))
    return buf.tobytes()


def png_chunk(kind: bytes, payload: bytes) -> bytes:
    return (
        struct.pack(">I", len(payload))
        + kind
        + payload
        + struct.pack(">I", zlib.crc32(kind + payload))
    )


def test_jpeg_cut_short_with_end_marker_appended_is_corrupt(capfd):
    data = toy_jpeg()
    cut = data[: len(data) // 2] + b"\xff\xd9"
    # OpenCV alone decodes this into an image whose lower half is flat grey
    raw = cv2.imdecode(np.frombuffer(cut, np.uint8), cv2.IMREAD_COLOR)
    assert raw is not None and raw[-10:].std() == 0
    capfd.readouterr()  # (and libjpeg printed its warning on stderr)
    with pytest.raises(DetservoError) as info:
        decode_rgb(cut, "half.jpg")
    assert str(info.value) == (
        "half.jpg: corrupt JPEG (the decoder reports: "
        "Corrupt JPEG data: premature end of data segment)"
    )
    assert "Corrupt JPEG data" not in capfd.readouterr().err  # reported once, in the error


def test_bytes_after_the_end_marker_are_fine():
    data = toy_jpeg()
    rgb, info = decode_rgb(data + b"trailing bytes after FF D9" * 20, "trail.jpg")
    assert (info.format, info.width, info.height) == ("jpeg", 160, 120)
    assert np.array_equal(rgb, decode_rgb(data)[0])
    png = png_bytes(np.zeros((5, 6, 3), np.uint8))
    assert decode_rgb(png + b"after IEND")[0].shape == (5, 6, 3)


def test_truncated_and_bad_crc_png():
    png = png_bytes(np.random.default_rng(4).integers(0, 255, (40, 50, 3), dtype=np.uint8))
    iend = png_chunk(b"IEND", b"")
    with pytest.raises(DetservoError, match=r"t.png: truncated PNG \(its chunks end before"):
        decode_rgb(png[: len(png) // 2] + iend, "t.png")  # IEND at the end, IDAT cut short
    at = png.index(b"IDAT")
    (length,) = struct.unpack(">I", png[at - 4 : at])
    crc = at + 4 + length  # the IDAT data is intact, its CRC is not
    bad_crc = png[:crc] + bytes([png[crc] ^ 0xFF]) + png[crc + 1 :]
    with pytest.raises(DetservoError, match=r"c.png: corrupt PNG .*IDAT: CRC error"):
        decode_rgb(bad_crc, "c.png")


def test_unrelated_stderr_output_passes_through_the_capture(capfd):
    import os

    from detservo.datasets import imageio

    # what the decoder prints is kept; a line written to fd 2 meanwhile is passed on
    real = imageio.cv2.imdecode

    def noisy(array, flags):
        os.write(2, b"some other line\n")
        return real(array, flags)

    data = toy_jpeg()
    imageio.cv2.imdecode = noisy
    try:
        raw, messages = imageio.imdecode_with_messages(data[: len(data) // 2] + b"\xff\xd9")
    finally:
        imageio.cv2.imdecode = real
    assert raw is not None
    assert messages == b"Corrupt JPEG data: premature end of data segment\n"
    err = capfd.readouterr().err
    assert "some other line" in err and "Corrupt JPEG" not in err
