"""Surface appearance: procedural and photo textures, evaluated per pixel (numpy).

A :class:`Surface` belongs to one primitive and is fixed in that primitive's frame,
so its pattern moves with the object. A surface point p (metres, primitive frame)
with face normal n (primitive frame) gets texture coordinates (s, t) in metres:

- planar mapping (boxes, plates): the face's dominant normal axis k = argmax |n_k|
  picks the plane, k = z: (s, t) = (x, y); k = x: (y, z); k = y: (x, z) (a triplanar
  projection with hard selection: a box face shows its pattern undistorted);
- cylindrical (cylinders): (s, t) = (r atan2(y, x), z) on the mantle, planar on
  the caps (|n_z| > 0.7);
- spherical (spheres of radius r, centre (0, 0, r)): (s, t) = (r atan2(y, x),
  r acos((z - r) / r)).

With u = s / scale, v = t / scale (scale in metres per pattern cell), the albedo
(linear RGB in 0..1) of each kind is

- ``flat``: c0;
- ``checker``: c0 where floor(u) + floor(v) is even, else c1;
- ``stripes``: c0 where floor(u cos(angle) + v sin(angle)) is even, else c1;
- ``noise``: c0 + (c1 - c0) N(u, v), N value noise: lattice values in [0, 1) from
  an integer hash of (i, j, seed), blended with the smoothstep 3 f^2 - 2 f^3
  between lattice points, three octaves (frequency x 2, weight x 1/2, normalised
  to [0, 1));
- ``photo``: photo ``photo`` of the bank at column frac(u) W, row frac(v) H
  (nearest pixel), as albedo RGB / 255.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from detservo.errors import DetservoError

KINDS = ("flat", "checker", "stripes", "noise", "photo")
"""The texture kinds, in code order."""

MAPPINGS = ("planar", "cylindrical", "spherical")

PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")
PHOTO_SIZE = 256
"""Side (px) every photo is resized to in the bank (so one array holds them all)."""


@dataclass(frozen=True)
class Surface:
    """A texture on one primitive (module doc): kind, colours c0 and c1, cell size (m)."""

    kind: str
    colour: tuple[float, float, float]
    colour2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 0.1
    angle: float = 0.0
    seed: int = 0
    photo: int = 0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown surface kind '{self.kind}' ({', '.join(KINDS)})")
        if not self.scale > 0:
            raise ValueError("surface scale must be > 0 metres")


PLANE_YZ, PLANE_XZ, PLANE_XY, MANTLE, SPHERE = range(5)
"""Texture-coordinate codes of a face: the planar projections, the cylinder's mantle, a sphere."""


def face_codes(n: np.ndarray, mapping: np.ndarray) -> np.ndarray:
    """The texture-coordinate code (k,) of faces with primitive-frame normals ``n`` (k, 3)
    and primitive mapping (k,) of :data:`MAPPINGS` (module doc)."""
    code = np.argmax(np.abs(n), axis=1)  # 0, 1, 2: PLANE_YZ, PLANE_XZ, PLANE_XY
    code[(mapping == 1) & (np.abs(n[:, 2]) <= 0.7)] = MANTLE
    code[mapping == 2] = SPHERE
    return code


def texture_coordinates(
    p: np.ndarray, code: np.ndarray, radius: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(s, t) in metres for primitive-frame points ``p`` (N, 3) on faces of ``code`` (N,)
    (:func:`face_codes`), ``radius`` (N,) that of the cylinder or sphere (module doc)."""
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    s = np.where(code == PLANE_YZ, y, x)
    t = np.where(code == PLANE_XY, y, z)
    curved = np.flatnonzero(code >= MANTLE)
    if len(curved):
        r = radius[curved]
        s[curved] = r * np.arctan2(y[curved], x[curved])
        sph = code[curved] == SPHERE
        cos_polar = np.clip((z[curved] - r) / np.maximum(r, 1e-12), -1.0, 1.0)
        t[curved] = np.where(sph, r * np.arccos(cos_polar), z[curved])
    return s, t


def _hash01(i: np.ndarray, j: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """A value in [0, 1) per integer lattice point (i, j) and seed (a multiply-xorshift hash)."""
    h = i.astype(np.int64).astype(np.uint32) * np.uint32(0x8DA6B343)
    h ^= j.astype(np.int64).astype(np.uint32) * np.uint32(0xD8163841)
    h ^= seed.astype(np.int64).astype(np.uint32) * np.uint32(0xCB1AB31F)
    h ^= h >> np.uint32(13)
    h *= np.uint32(0x5BD1E995)
    h ^= h >> np.uint32(15)
    return (h >> np.uint32(8)).astype(np.float32) * np.float32(1.0 / (1 << 24))


def value_noise(u: np.ndarray, v: np.ndarray, seed: np.ndarray, octaves: int = 3) -> np.ndarray:
    """Fractal value noise in [0, 1) at (u, v) (module doc)."""
    total = np.zeros(np.shape(u), np.float32)
    weight, norm = 1.0, 0.0
    for octave in range(octaves):
        f = float(1 << octave)
        x, y = u * f, v * f
        i, j = np.floor(x), np.floor(y)
        fx, fy = (x - i).astype(np.float32), (y - j).astype(np.float32)
        fx = fx * fx * (3 - 2 * fx)
        fy = fy * fy * (3 - 2 * fy)
        sd = seed + octave * 7919
        a = _hash01(i, j, sd)
        b = _hash01(i + 1, j, sd)
        c = _hash01(i, j + 1, sd)
        d = _hash01(i + 1, j + 1, sd)
        total += np.float32(weight) * ((a + (b - a) * fx) * (1 - fy) + (c + (d - c) * fx) * fy)
        norm += weight
        weight *= 0.5
    return total / np.float32(norm)


def surface_albedo(
    surfaces: list[Surface],
    index: np.ndarray,
    s: np.ndarray,
    t: np.ndarray,
    photos: np.ndarray | None = None,
) -> np.ndarray:
    """Albedo (N, 3) float32 at texture coordinates (s, t) of surface ``surfaces[index]``."""
    kinds = np.array([KINDS.index(x.kind) for x in surfaces], np.int64)
    c0 = np.array([x.colour for x in surfaces], np.float32)
    c1 = np.array([x.colour2 for x in surfaces], np.float32)
    scale = np.array([x.scale for x in surfaces], np.float64)
    kind = kinds[index]
    out = np.empty((len(index), 3), np.float32)
    for code in np.unique(kind).tolist():
        sel = np.flatnonzero(kind == code)
        i = index[sel]
        if code == 0:  # flat
            out[sel] = c0[i]
            continue
        u, v = s[sel] / scale[i], t[sel] / scale[i]
        if code == 4:  # photo
            if photos is None or len(photos) == 0:
                raise ValueError("a photo surface needs a photo bank")
            k = np.array([x.photo for x in surfaces], np.int64)[i] % len(photos)
            ph, pw = photos.shape[1:3]
            col = np.minimum((u % 1.0 * pw).astype(np.int64), pw - 1)
            row = np.minimum((v % 1.0 * ph).astype(np.int64), ph - 1)
            out[sel] = photos[k, row, col] * np.float32(1.0 / 255.0)
            continue
        if code == 1:  # checker
            mix = ((np.floor(u) + np.floor(v)) % 2).astype(np.float32)
        elif code == 2:  # stripes
            ang = np.array([x.angle for x in surfaces])[i]
            mix = (np.floor(u * np.cos(ang) + v * np.sin(ang)) % 2).astype(np.float32)
        else:  # noise
            seed = np.array([x.seed for x in surfaces], np.int64)[i]
            mix = value_noise(u, v, seed)
        a = c0[i]
        out[sel] = a + (c1[i] - a) * mix[:, None]
    return out


def surface_image(
    surface: Surface, width: int, height: int, metres_per_px: float, photos=None
) -> np.ndarray:
    """The surface seen head-on as an RGB uint8 image: pixel (u, v) at s = u m, t = v m
    (m = ``metres_per_px``); a photo surface shows its whole photo resized."""
    if surface.kind == "photo":
        if photos is None or len(photos) == 0:
            raise ValueError("a photo surface needs a photo bank")
        img = photos[surface.photo % len(photos)]
        return cv2.resize(img, (width, height), interpolation=cv2.INTER_LINEAR)
    uu, vv = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    index = np.zeros(uu.size, np.int64)
    alb = surface_albedo([surface], index, uu.ravel() * metres_per_px, vv.ravel() * metres_per_px)
    return np.clip(np.round(alb * 255.0), 0, 255).astype(np.uint8).reshape(height, width, 3)


def load_photos(folder: str | Path, limit: int = 200, size: int = PHOTO_SIZE) -> np.ndarray:
    """The photo bank: up to ``limit`` images of ``folder`` (sorted by name, read with
    OpenCV, RGB), each resized to ``size`` x ``size``; (P, size, size, 3) uint8.

    A missing folder, a folder without images or an image OpenCV cannot read is a
    DetservoError naming it.
    """
    root = Path(folder)
    if not root.is_dir():
        raise DetservoError(f"{root}: textures folder not found")
    files = sorted(p for p in root.iterdir() if p.suffix.lower() in PHOTO_SUFFIXES)[:limit]
    if not files:
        raise DetservoError(
            f"{root}: textures folder holds no images ({', '.join(PHOTO_SUFFIXES)})"
        )
    bank = np.empty((len(files), size, size, 3), np.uint8)
    for k, path in enumerate(files):
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise DetservoError(f"{path}: not a readable image")
        bank[k] = cv2.resize(
            cv2.cvtColor(img, cv2.COLOR_BGR2RGB), (size, size), interpolation=cv2.INTER_AREA
        )
    return bank
