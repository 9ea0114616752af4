"""Safe image reading: header size check before decoding, strict decoding, RGB out.

Every image in detservo is read through :func:`read_rgb`, which

1. reads the pixel size from the file header (PNG, JPEG, BMP, WebP) and refuses an
   image larger than ``max_pixels`` before anything is decoded (a 30000 x 30000
   header is refused without allocating 2.7 GB);
2. refuses truncated files: a JPEG without an end-of-image marker, a PNG whose
   chunks stop before its IEND chunk. Bytes after the end (after JPEG's ``FF D9``,
   after PNG's IEND) are ignored, as decoders ignore them;
3. refuses corrupt data the decoder notices. OpenCV's libjpeg decodes a JPEG whose
   entropy-coded data is cut short (say, cut in half and ``FF D9`` appended) into
   an image with a flat grey bottom, and says so only as a warning it prints on
   stderr ("Corrupt JPEG data: premature end of data segment", "Premature end of
   JPEG file"). JPEGs are therefore decoded with file descriptor 2 redirected to a
   temporary file (:func:`imdecode_with_messages`); those warnings make the image an
   error, anything else there is passed on to stderr. (Pillow does not notice the
   case above, and is not a dependency of the robot install.) libpng refuses a
   truncated PNG or a bad CRC itself; its message is added to the error;
4. decodes with OpenCV and converts to 3-channel 8-bit RGB: grayscale is repeated
   over the channels, alpha is dropped, 16-bit samples are scaled by 255/65535.
   What was converted is returned so reports can say it;
5. applies the EXIF orientation (:func:`exif_orientation`, :func:`apply_orientation`):
   the pixels returned, and the width and height reported, are those of the image as
   it is displayed, the image that phone cameras, browsers, labelling tools and
   ``cv2.imread`` show and that labels are drawn on. A JPEG stored 160 x 120 with
   Orientation 6 (rotate 90 degrees clockwise to display) is read as 120 x 160.
   Files are kept as they are (a dataset's ``images/`` holds the source's bytes, tag
   included), so every read of an image goes through this one function.
"""

from __future__ import annotations

import contextlib
import os
import re
import struct
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from detservo.errors import DetservoError

MAX_PIXELS = 50_000_000
"""Default limit on width * height (50 Mpx: above any camera a robot carries)."""

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".webp")


def image_files(folder: Path, suffixes: tuple[str, ...] = IMAGE_SUFFIXES) -> list[Path]:
    """The files below ``folder`` (at any depth) whose suffix is one of ``suffixes``
    (case-insensitive), sorted."""
    return sorted(p for p in folder.rglob("*") if p.suffix.lower() in suffixes and p.is_file())


@dataclass(frozen=True)
class ImageInfo:
    """What the file held before conversion to 8-bit RGB, and the size it is displayed at."""

    width: int  # as displayed: after the EXIF orientation
    height: int
    format: str  # "jpeg" | "png" | "bmp" | "webp"
    conversions: tuple[str, ...] = ()  # e.g. ("16-bit", "grayscale", "alpha")
    orientation: int = 1  # the EXIF orientation applied (1: stored as displayed)

    def size_text(self) -> str:
        """``"W x H"``; where the EXIF orientation swapped the sides, also the stored size."""
        if self.orientation >= 5:
            return (
                f"{self.width} x {self.height} as displayed (stored {self.height} x "
                f"{self.width}, EXIF orientation {self.orientation})"
            )
        return f"{self.width} x {self.height}"


EXIF_ORIENTATION_TAG = 0x0112

# EXIF orientation -> (transpose, flip rows, flip columns), applied in that order, that
# turn the stored pixels into the displayed image (TIFF 6.0 / EXIF 2.3, tag 274):
# 2 mirror left-right, 3 rotate 180, 4 mirror top-bottom, 5 transpose, 6 rotate 90
# clockwise, 7 transverse, 8 rotate 90 counter-clockwise.
_ORIENTATIONS = {
    1: (False, False, False),
    2: (False, False, True),
    3: (False, True, True),
    4: (False, True, False),
    5: (True, False, False),
    6: (True, False, True),
    7: (True, True, True),
    8: (True, True, False),
}


def exif_orientation(data: bytes, fmt: str) -> int:
    """The EXIF Orientation (1-8) of an encoded image; 1 where it has none.

    The EXIF block is looked for where each format keeps it: a JPEG's APP1 segment
    starting ``Exif\\0\\0`` (before the first scan), a PNG's ``eXIf`` chunk, a
    WebP's ``EXIF`` chunk (as OpenCV's own decoders look). Unreadable EXIF, or a
    value outside 1-8, reads as 1, as decoders treat it.
    """
    tiff = {"jpeg": _jpeg_exif, "png": _png_exif, "webp": _webp_exif}.get(fmt, lambda _: None)(data)
    value = _tiff_orientation(tiff) if tiff else None
    return value if value in _ORIENTATIONS else 1


def _jpeg_exif(data: bytes) -> bytes | None:
    i, n = 2, len(data)
    while i + 4 <= n and data[i] == 0xFF:
        marker = data[i + 1]
        if marker == 0xFF:
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        if marker in (0xDA, 0xD9):  # start of scan, end of image: no metadata after
            return None
        seg_len = struct.unpack(">H", data[i + 2 : i + 4])[0]
        body = data[i + 4 : i + 2 + seg_len]
        if marker == 0xE1 and body[:6] == b"Exif\0\0":
            return body[6:]
        i += 2 + seg_len
    return None


def _png_exif(data: bytes) -> bytes | None:
    i, n = 8, len(data)
    while i + 12 <= n:
        (length,) = struct.unpack(">I", data[i : i + 4])
        kind = data[i + 4 : i + 8]
        if kind == b"eXIf":
            return data[i + 8 : i + 8 + length]
        if kind in (b"IDAT", b"IEND"):  # eXIf must come before the image data
            return None
        i += 12 + length
    return None


def _webp_exif(data: bytes) -> bytes | None:
    i, n = 12, len(data)
    while i + 8 <= n:
        kind = data[i : i + 4]
        (length,) = struct.unpack("<I", data[i + 4 : i + 8])
        if kind == b"EXIF":
            body = data[i + 8 : i + 8 + length]
            return body[6:] if body[:6] == b"Exif\0\0" else body
        i += 8 + length + (length & 1)  # chunks are padded to an even size
    return None


def _tiff_orientation(tiff: bytes) -> int | None:
    """The Orientation entry of a TIFF structure's first IFD (SHORT, or LONG), else None."""
    if len(tiff) < 8 or tiff[:2] not in (b"II", b"MM"):
        return None
    order = "<" if tiff[:2] == b"II" else ">"
    magic, ifd = struct.unpack(order + "HI", tiff[2:8])
    if magic != 42 or ifd + 2 > len(tiff):
        return None
    (count,) = struct.unpack(order + "H", tiff[ifd : ifd + 2])
    for k in range(count):
        entry = tiff[ifd + 2 + 12 * k : ifd + 14 + 12 * k]
        if len(entry) < 12:
            return None
        tag, kind, n = struct.unpack(order + "HHI", entry[:8])
        if tag != EXIF_ORIENTATION_TAG or n < 1:
            continue
        if kind == 3:  # SHORT
            return struct.unpack(order + "H", entry[8:10])[0]
        if kind == 4:  # LONG
            return struct.unpack(order + "I", entry[8:12])[0]
        return None
    return None


def apply_orientation(pixels: np.ndarray, orientation: int) -> np.ndarray:
    """The stored pixels (H, W[, C]) turned into the displayed image for an EXIF
    orientation (1-8; see :data:`_ORIENTATIONS`): 5-8 give a W x H image."""
    transpose, flip_rows, flip_cols = _ORIENTATIONS[orientation]
    if transpose:
        pixels = pixels.swapaxes(0, 1)
    if flip_rows:
        pixels = pixels[::-1]
    if flip_cols:
        pixels = pixels[:, ::-1]
    return np.ascontiguousarray(pixels)


def header_size(data: bytes, path: str | Path = "<bytes>") -> tuple[str, int, int]:
    """(format, width, height) read from the header bytes alone: the stored size, before
    any EXIF orientation (:func:`decode_rgb` reports the displayed size).

    Raises DetservoError for an unknown format or a header that cannot be parsed.
    """
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        if len(data) < 24 or data[12:16] != b"IHDR":
            raise DetservoError("corrupt PNG header", where=path)
        width, height = struct.unpack(">II", data[16:24])
        return "png", width, height
    if data[:2] == b"\xff\xd8":
        return ("jpeg", *_jpeg_size(data, path))
    if data[:2] == b"BM" and len(data) >= 26:
        width, height = struct.unpack("<ii", data[18:26])
        return "bmp", abs(width), abs(height)
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return ("webp", *_webp_size(data, path))
    raise DetservoError(
        "not an image (unknown format; expected JPEG, PNG, BMP or WebP)", where=path
    )


def _jpeg_size(data: bytes, path: str | Path) -> tuple[int, int]:
    i = 2
    n = len(data)
    while i + 4 <= n:
        if data[i] != 0xFF:
            raise DetservoError("corrupt JPEG header (bad marker)", where=path)
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        seg_len = struct.unpack(">H", data[i + 2 : i + 4])[0]
        # SOF0..SOF15 except DHT (C4), JPG (C8), DAC (CC)
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if i + 9 > n:
                break
            height, width = struct.unpack(">HH", data[i + 5 : i + 9])
            return width, height
        i += 2 + seg_len
    raise DetservoError("corrupt JPEG header (no frame size found)", where=path)


def _webp_size(data: bytes, path: str | Path) -> tuple[int, int]:
    chunk = data[12:16]
    if chunk == b"VP8 " and len(data) >= 30:
        w, h = struct.unpack("<HH", data[26:30])
        return w & 0x3FFF, h & 0x3FFF
    if chunk == b"VP8L" and len(data) >= 25:
        b = data[21:25]
        w = 1 + (((b[1] & 0x3F) << 8) | b[0])
        h = 1 + (((b[3] & 0x0F) << 10) | (b[2] << 2) | ((b[1] & 0xC0) >> 6))
        return w, h
    if chunk == b"VP8X" and len(data) >= 30:
        w = 1 + int.from_bytes(data[24:27], "little")
        h = 1 + int.from_bytes(data[27:30], "little")
        return w, h
    raise DetservoError("corrupt WebP header", where=path)


def _check_complete(fmt: str, data: bytes, path: str | Path) -> None:
    if fmt == "jpeg" and b"\xff\xd9" not in data:
        raise DetservoError("truncated JPEG (no end-of-image marker)", where=path)
    if fmt == "png" and not _png_complete(data):
        raise DetservoError("truncated PNG (its chunks end before the IEND chunk)", where=path)


def _png_complete(data: bytes) -> bool:
    """True when the chunks after the signature reach an IEND chunk within ``data``."""
    i, n = 8, len(data)
    while i + 12 <= n:
        (length,) = struct.unpack(">I", data[i : i + 4])
        kind = data[i + 4 : i + 8]
        i += 12 + length  # length, type, data, CRC
        if i > n:
            return False
        if kind == b"IEND":
            return True
    return False


# libjpeg warnings that mean the pixels are not what was encoded. Not among them:
# "extraneous bytes before marker 0xd9" (junk after the last scan, which was whole)
# and a bad ICC marker (metadata only).
_JPEG_CORRUPT = re.compile(
    rb"^(?:Corrupt JPEG data: (?!bad ICC marker|\d+ extraneous bytes before marker 0xd9)"
    rb".*|Premature end of JPEG file|Inconsistent progression sequence.*)$",
    re.MULTILINE,
)
_LIBPNG_ERROR = re.compile(rb"^libpng error: .*$", re.MULTILINE)

_capture_lock = threading.Lock()
_capture_file = None  # a temporary file, opened on first use, one per process


def _reset_after_fork() -> None:
    global _capture_lock, _capture_file
    _capture_lock = threading.Lock()
    _capture_file = None


if hasattr(os, "register_at_fork"):  # a forked data loader worker gets its own lock and file
    os.register_at_fork(after_in_child=_reset_after_fork)


def imdecode_with_messages(data: bytes) -> tuple[np.ndarray | None, bytes]:
    """``cv2.imdecode(data, IMREAD_UNCHANGED)`` and what the decoder printed on stderr.

    libjpeg and libpng print their warnings and errors to file descriptor 2, so fd 2
    is pointed at a temporary file for the call. fd 2 is shared by the process: the
    calls are serialised by a lock, and whatever else was written to fd 2 meanwhile
    (by other threads) is written on to the real stderr afterwards. Where fd 2 cannot
    be duplicated the image is decoded without capturing and the messages are empty.
    """
    global _capture_file
    array = np.frombuffer(data, np.uint8)
    with _capture_lock:
        with contextlib.suppress(AttributeError, OSError, ValueError):  # no or closed stderr
            sys.stderr.flush()
        try:
            saved = os.dup(2)
        except OSError:
            return cv2.imdecode(array, cv2.IMREAD_UNCHANGED), b""
        captured = b""
        try:
            if _capture_file is None:
                _capture_file = tempfile.TemporaryFile()  # noqa: SIM115 (kept for the process)
            _capture_file.seek(0)
            _capture_file.truncate()
            os.dup2(_capture_file.fileno(), 2)
            try:
                raw = cv2.imdecode(array, cv2.IMREAD_UNCHANGED)
            finally:
                os.dup2(saved, 2)
            _capture_file.seek(0)
            captured = _capture_file.read()
        finally:
            os.close(saved)
    messages = b"".join(m.group(0) + b"\n" for m in _decoder_lines(captured))
    rest = _JPEG_CORRUPT.sub(b"", _LIBPNG_ERROR.sub(b"", captured)).replace(b"\n\n", b"\n")
    if rest.strip():
        _write_stderr(rest)
    return raw, messages


def _decoder_lines(captured: bytes) -> list[re.Match]:
    return [*_JPEG_CORRUPT.finditer(captured), *_LIBPNG_ERROR.finditer(captured)]


def _write_stderr(data: bytes) -> None:
    try:
        while data:
            data = data[os.write(2, data) :]
    except OSError:
        pass


def decode_rgb(
    data: bytes, path: str | Path = "<bytes>", max_pixels: int = MAX_PIXELS
) -> tuple[np.ndarray, ImageInfo]:
    """Decode encoded image bytes into an HxWx3 uint8 RGB array of the displayed image
    (EXIF orientation applied) and its :class:`ImageInfo` (see module doc)."""
    fmt, width, height = header_size(data, path)
    if width <= 0 or height <= 0:
        raise DetservoError(f"image header declares an empty size {width} x {height}", where=path)
    if width * height > max_pixels:
        raise DetservoError(
            f"image header declares {width} x {height} pixels, over the limit of "
            f"{max_pixels:,} pixels (refused before decoding)",
            where=path,
        )
    _check_complete(fmt, data, path)
    if fmt == "jpeg":
        raw, messages = imdecode_with_messages(data)
        corrupt = _JPEG_CORRUPT.search(messages)
        if corrupt:
            said = corrupt.group(0).decode("ascii", "replace")
            kind = "truncated" if said.startswith("Premature end") else "corrupt"
            raise DetservoError(f"{kind} JPEG (the decoder reports: {said})", where=path)
    else:
        raw = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        messages = b""
        if raw is None:  # decode again to learn why (libpng says it on stderr)
            raw, messages = imdecode_with_messages(data)
    if raw is None:
        said = messages.decode("ascii", "replace").strip().replace("\n", "; ")
        raise DetservoError(
            f"corrupt {fmt.upper()} (OpenCV cannot decode it{': ' + said if said else ''})",
            where=path,
        )
    conversions: list[str] = []
    if raw.dtype == np.uint16:
        raw = (raw.astype(np.uint32) * 255 + 32767) // 65535
        raw = raw.astype(np.uint8)
        conversions.append("16-bit")
    elif raw.dtype != np.uint8:
        raise DetservoError(f"unsupported sample type {raw.dtype}", where=path)
    if raw.ndim == 2:
        rgb = np.repeat(raw[:, :, None], 3, axis=2)
        conversions.append("grayscale")
    elif raw.shape[2] == 4:
        rgb = cv2.cvtColor(raw, cv2.COLOR_BGRA2RGB)
        conversions.append("alpha")
    elif raw.shape[2] == 3:
        rgb = cv2.cvtColor(raw, cv2.COLOR_BGR2RGB)
    elif raw.shape[2] == 1:
        rgb = np.repeat(raw, 3, axis=2)
        conversions.append("grayscale")
    else:
        raise DetservoError(f"unsupported channel count {raw.shape[2]}", where=path)
    if rgb.shape[:2] != (height, width):
        raise DetservoError(
            f"decoded size {rgb.shape[1]} x {rgb.shape[0]} differs from header {width} x {height}",
            where=path,
        )
    orientation = exif_orientation(data, fmt)
    rgb = apply_orientation(rgb, orientation)
    shown_h, shown_w = rgb.shape[:2]
    return rgb, ImageInfo(shown_w, shown_h, fmt, tuple(conversions), orientation)


def read_bytes(path: str | Path) -> bytes:
    """The file's bytes; a missing or unreadable file becomes a one-line DetservoError."""
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise DetservoError("image file not found", where=path) from None
    except IsADirectoryError:
        raise DetservoError("is a directory, not an image file", where=path) from None
    except OSError as exc:
        raise DetservoError(f"cannot read image: {exc.strerror}", where=path) from None
    except ValueError:  # a NUL byte in the path
        raise DetservoError("not a valid path", where=repr(str(path))) from None


def read_rgb(path: str | Path, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """Read an image file as HxWx3 uint8 RGB, with all the checks of :func:`decode_rgb`."""
    return decode_rgb(read_bytes(path), path, max_pixels)[0]


def write_image(path: str | Path, rgb: np.ndarray, jpeg_quality: int = 92) -> None:
    """Encode an RGB array to ``path`` (format from the suffix: .jpg/.jpeg or .png)."""
    path = Path(path)
    suffix = path.suffix.lower()
    bgr = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    if suffix in (".jpg", ".jpeg"):
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    elif suffix == ".png":
        ok, buf = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    else:
        raise DetservoError(
            f"cannot write images of type '{suffix}' (use .jpg or .png)", where=path
        )
    if not ok:
        raise DetservoError("image encoding failed", where=path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(buf.tobytes())
