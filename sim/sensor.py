"""Optics and sensor: from scene radiance to the 8-bit picture a camera writes.

Order (each step optional): lens blur (defocus, Gaussian of ``defocus_sigma_px``),
motion blur (a line kernel of ``motion_blur_px`` along ``motion_blur_deg``),
vignetting (cos^4-like falloff), exposure, photon noise (Gaussian-approximated Poisson on
``full_well_e`` electrons at white), read noise (Gaussian, electrons), gamma,
quantization to ``bits`` (8: uint8; 10-16: uint16 holding that many bits, as
machine-vision cameras write 12-bit data in 16-bit files); JPEG is a writer option. Randomness comes from the ``rng``
argument only.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["Sensor", "apply_sensor", "motion_kernel", "lens_blur_supersampled"]


@dataclass(frozen=True)
class Sensor:
    exposure: float = 1.0  # radiance 1.0 saturates at exposure 1
    lens_psf_sigma_px: float = 0.7  # the lens's own blur, applied before pixel integration
    defocus_sigma_px: float = 0.0  # extra blur of a defocused view
    motion_blur_px: float = 0.0
    motion_blur_deg: float = 0.0
    vignetting: float = 0.15  # relative fall-off in the corners
    full_well_e: float = 6000.0
    read_noise_e: float = 6.0
    gamma: float = 1.0 / 2.2
    noise: bool = True
    bits: int = 8  # output bit depth: 8 -> uint8, 9-16 -> uint16 with values up to 2**bits - 1


def motion_kernel(length_px: float, angle_deg: float) -> np.ndarray:
    """A normalized line kernel of the given length and direction (anti-aliased ends)."""
    n = int(np.ceil(length_px)) | 1
    n = max(n, 3)
    k = np.zeros((n, n), np.float32)
    c = (n - 1) / 2.0
    t = np.linspace(-length_px / 2, length_px / 2, 8 * n)
    a = np.radians(angle_deg)
    xs, ys = c + t * np.cos(a), c + t * np.sin(a)
    for x, y in zip(xs, ys):
        x0, y0 = int(np.floor(x)), int(np.floor(y))
        fx, fy = x - x0, y - y0
        for dx, dy, w in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
            if 0 <= x0 + dx < n and 0 <= y0 + dy < n:
                k[y0 + dy, x0 + dx] += w
    return k / k.sum()


def lens_blur_supersampled(img_ss: np.ndarray, sigma_px: float, ss: int) -> np.ndarray:
    """The lens PSF applied to a super-sampled radiance image, before the pixels integrate it.

    Blurring before the box filter of the pixel area, not after, is what keeps
    sub-pixel edge positions exact: a step sampled ss times per pixel and then
    averaged is quantized to 1/ss of a pixel; smoothed first, it is not.
    """
    if sigma_px <= 0:
        return img_ss
    return cv2.GaussianBlur(img_ss, (0, 0), sigma_px * ss)


def _vignette(h: int, w: int, strength: float) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((x - (w - 1) / 2) ** 2 + (y - (h - 1) / 2) ** 2) / (((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2)
    return (1.0 - strength * r2).astype(np.float32)


def apply_sensor(radiance: np.ndarray, sensor: Sensor, rng: np.random.Generator) -> np.ndarray:
    """Radiance (H, W) or (H, W, 3) float, 1.0 = white at exposure 1 -> uint8 (uint16 when
    ``sensor.bits`` > 8) image (BGR if colour)."""
    img = np.asarray(radiance, dtype=np.float32)
    if sensor.defocus_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), sensor.defocus_sigma_px)
    if sensor.motion_blur_px > 0.5:
        img = cv2.filter2D(img, -1, motion_kernel(sensor.motion_blur_px, sensor.motion_blur_deg),
                           borderType=cv2.BORDER_REFLECT)
    h, w = img.shape[:2]
    if sensor.vignetting > 0:
        v = _vignette(h, w, sensor.vignetting)
        img = img * (v[..., None] if img.ndim == 3 else v)
    img = np.clip(img * sensor.exposure, 0.0, None)
    if sensor.noise:
        # photon (shot) noise and read noise; at these counts Poisson is Gaussian
        # with variance equal to the mean, which is what is drawn (in float32: fast)
        electrons = np.minimum(img, 4.0) * sensor.full_well_e
        sigma = np.sqrt(electrons + sensor.read_noise_e**2)
        img = (electrons + sigma * rng.standard_normal(img.shape, dtype=np.float32)) / sensor.full_well_e
    img = np.clip(img, 0.0, 1.0)
    img = np.power(img, sensor.gamma, dtype=np.float32)
    if not 8 <= sensor.bits <= 16:
        raise ValueError(f"bits: must be 8-16, got {sensor.bits}")
    top = float(2**sensor.bits - 1)
    return np.clip(np.rint(img * top), 0, top).astype(np.uint8 if sensor.bits == 8 else np.uint16)
