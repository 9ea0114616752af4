"""Camera image effects: exposure, white balance, blur, sensor noise, JPEG artefacts,
and random backgrounds for the pixels behind the field.

All effects take an RGB uint8 image and a ``numpy.random.Generator`` and return a
new RGB uint8 image; the same generator state gives the same output.

- exposure and white balance: I' = clip(I * g * w_c), gain g, per-channel w_c;
- blur: Gaussian with standard deviation sigma (px);
- sensor noise: I' = clip(I + N(0, sigma^2)) per pixel and channel;
- JPEG: encode at quality q and decode.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class EffectsConfig:
    """Ranges the effects are drawn from (uniform unless noted)."""

    exposure: tuple[float, float] = (0.7, 1.35)  # gain, drawn log-uniformly
    white_balance: float = 0.08  # per-channel gain in [1 - wb, 1 + wb]
    blur_probability: float = 0.4
    blur_sigma: tuple[float, float] = (0.4, 1.4)  # px
    noise_sigma: tuple[float, float] = (0.0, 6.0)  # grey levels
    jpeg_probability: float = 0.3
    jpeg_quality: tuple[int, int] = (40, 90)

    def __post_init__(self):
        for name in ("exposure", "blur_sigma", "noise_sigma", "jpeg_quality"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ValueError(f"{name}: expected [min, max] with min <= max, got {[lo, hi]}")
        if self.exposure[0] <= 0:
            raise ValueError("exposure gains must be > 0")
        if not (0 <= self.blur_probability <= 1 and 0 <= self.jpeg_probability <= 1):
            raise ValueError("probabilities must lie in [0, 1]")
        if not 1 <= self.jpeg_quality[0] <= self.jpeg_quality[1] <= 100:
            raise ValueError("jpeg_quality must lie in [1, 100]")


def exposure_white_balance(rgb: np.ndarray, gain: float, channel_gains) -> np.ndarray:
    """I' = clip(I * gain * w_c) per channel c."""
    m = np.diag(np.asarray(channel_gains, dtype=np.float64) * gain)
    return cv2.transform(rgb, m)


def gaussian_blur(rgb: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0:
        return rgb
    return cv2.GaussianBlur(rgb, (0, 0), sigmaX=sigma, sigmaY=sigma)


def sensor_noise(rgb: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    if sigma <= 0:
        return rgb
    # OpenCV's generator (fast), seeded from ``rng`` so the result is reproducible
    cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
    noise = np.empty((rgb.shape[0], rgb.size // rgb.shape[0]), np.int16)  # one channel
    cv2.randn(noise, 0.0, float(sigma))
    return cv2.add(rgb.astype(np.int16), noise.reshape(rgb.shape), dtype=cv2.CV_8U)


def jpeg_roundtrip(rgb: np.ndarray, quality: int) -> np.ndarray:
    ok, buf = cv2.imencode(".jpg", rgb, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)  # channel order is kept as given


def apply_effects(rgb: np.ndarray, rng: np.random.Generator, cfg: EffectsConfig) -> np.ndarray:
    """Exposure and white balance, then blur, noise and JPEG, each drawn from ``cfg``."""
    lo, hi = np.log(cfg.exposure)
    gain = float(np.exp(rng.uniform(lo, hi)))
    wb = rng.uniform(1 - cfg.white_balance, 1 + cfg.white_balance, 3)
    out = exposure_white_balance(rgb, gain, wb)
    if rng.random() < cfg.blur_probability:
        out = gaussian_blur(out, float(rng.uniform(*cfg.blur_sigma)))
    out = sensor_noise(out, float(rng.uniform(*cfg.noise_sigma)), rng)
    if rng.random() < cfg.jpeg_probability:
        out = jpeg_roundtrip(out, int(rng.integers(cfg.jpeg_quality[0], cfg.jpeg_quality[1] + 1)))
    return out


def random_background(width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """A cluttered hall-like backdrop: a vertical colour gradient, blurred rectangles, noise."""
    h, w = max(8, height // 8), max(8, width // 8)
    grey_top, grey_bottom = rng.uniform(40, 200), rng.uniform(30, 160)
    top = grey_top + rng.uniform(-35, 35, 3)  # mostly muted hall colours
    bottom = grey_bottom + rng.uniform(-35, 35, 3)
    t = np.linspace(0.0, 1.0, h)[:, None, None]
    img = np.broadcast_to(top * (1 - t) + bottom * t, (h, w, 3)).copy()
    for _ in range(int(rng.integers(3, 12))):
        x0, y0 = int(rng.integers(0, w)), int(rng.integers(0, h))
        x1, y1 = x0 + int(rng.integers(2, w // 2 + 3)), y0 + int(rng.integers(2, h // 2 + 3))
        img[y0:y1, x0:x1] = rng.uniform(0, 255, 3)
    img += rng.normal(0.0, 6.0, img.shape)
    small = np.clip(img, 0, 255).astype(np.uint8)
    return cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR)
