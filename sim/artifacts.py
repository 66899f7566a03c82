"""Image-space faults real footage has: rain streaks, snow flakes, lens flare (``sim.scene.Weather``).

Applied to the scene's radiance at pixel resolution, after the lens blur and
before the sensor (so the sensor's noise and tone curve apply to them):

- rain: short, thin, nearly vertical streaks (drops moving during the
  exposure), lit by the scene: brighter where the scene is bright;
- snow: small soft flakes, the same;
- flare: each of the brightest lights (saturated blobs) throws ghosts along
  the line through it and the image centre: two on the far side of the centre,
  one on its own side (soft discs of its colour, weaker the farther out).
"""

from __future__ import annotations

import cv2
import numpy as np

from sim.scene import Weather

__all__ = ["add_weather"]

GHOSTS = ((-0.45, 0.05, 24.0), (-0.9, 0.03, 40.0), (0.35, 0.02, 14.0))  # (position along the line, strength, radius px)


def _lit(radiance: np.ndarray, k: int = 31) -> np.ndarray:
    """The scene's light around each pixel (what a drop in front of it reflects), (H, W)."""
    return cv2.blur(radiance.mean(axis=2), (k, k))


def _streaks(radiance: np.ndarray, per_kpx: float, rng: np.random.Generator, snow: bool) -> np.ndarray:
    h, w = radiance.shape[:2]
    n = int(per_kpx * h * w / 1000)
    layer = np.zeros((h, w), np.uint8)
    for _ in range(n):
        x, y = float(rng.uniform(0, w)), float(rng.uniform(0, h))
        if snow:
            cv2.circle(layer, (int(x), int(y)), int(rng.integers(1, 4)), int(rng.integers(90, 255)), -1, cv2.LINE_AA)
        else:
            length, a = float(rng.uniform(8, 40)), np.radians(90.0 + rng.uniform(-12, 12))
            p1 = (int(x + length * np.cos(a)), int(y + length * np.sin(a)))
            cv2.line(layer, (int(x), int(y)), p1, int(rng.integers(60, 200)), 1, cv2.LINE_AA)
    if snow:
        layer = cv2.GaussianBlur(layer, (0, 0), 0.8)
    gain = 0.15 + 1.5 * _lit(radiance)  # drops shine with the light around them, and a little by themselves
    return (layer.astype(np.float32) / 255.0 * np.minimum(gain, 1.5).astype(np.float32))[..., None]


def _flare(radiance: np.ndarray, strength: float, lights: int = 6) -> np.ndarray:
    """Ghosts of the ``lights`` brightest saturated blobs; each ghost kind drawn on one layer and blurred once."""
    h, w = radiance.shape[:2]
    small = cv2.resize(radiance, (w // 4, h // 4), interpolation=cv2.INTER_AREA)
    peak = small.max(axis=2)
    n, labels, _, cents = cv2.connectedComponentsWithStats((peak > 1.5).astype(np.uint8))
    if n <= 1:
        return np.zeros_like(radiance)
    power = np.bincount(labels.ravel(), weights=peak.ravel(), minlength=n)[1:]
    colour = np.stack([np.bincount(labels.ravel(), weights=small[..., i].ravel(), minlength=n)[1:] for i in range(3)], -1)
    colour = colour / np.maximum(colour.max(axis=1, keepdims=True), 1e-6)
    c = np.array([(w - 1) / 2, (h - 1) / 2])
    out = np.zeros_like(radiance)
    brightest = np.argsort(-power)[:lights]
    for t, gain, radius in GHOSTS:
        layer = np.zeros_like(radiance)
        for k in brightest:
            p = cents[k + 1] * 4 + 1.5
            q = c + t * (p - c)
            level = strength * gain * min(power[k] / 50.0, 5.0)  # the light's power, in small-image pixels at 50
            cv2.circle(layer, (int(q[0]), int(q[1])), int(radius), tuple(float(level * x) for x in colour[k]), -1,
                       cv2.LINE_AA)
        out += cv2.GaussianBlur(layer, (0, 0), radius / 4)
    return out


def add_weather(radiance: np.ndarray, weather: Weather, rng: np.random.Generator) -> np.ndarray:
    """``radiance`` (H, W, 3) float32 with the weather's streaks, flakes and flare added."""
    out = radiance.astype(np.float32, copy=True)
    if weather.rain > 0:
        out += _streaks(radiance, weather.rain, rng, snow=False)
    if weather.snow > 0:
        out += _streaks(radiance, weather.snow, rng, snow=True)
    if weather.flare > 0:
        out += _flare(radiance, weather.flare)
    return out
