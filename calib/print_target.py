"""Printable targets: the board at true scale, as PNG (with its DPI) or PDF."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from calib.targets import draw_target, target_geometry

__all__ = ["Printable", "render_printable", "save_printable"]

M_PER_INCH = 0.0254


@dataclass(frozen=True)
class Printable:
    image: np.ndarray  # uint8 grey
    dpi: float
    size_m: tuple[float, float]  # of the whole sheet, margins included
    max_rounding_m: float  # worst shift of a cell edge to the printer's pixel grid


def render_printable(target, dpi: float, margin_m: float, caption: str = "") -> Printable:
    px_per_m = dpi / M_PER_INCH
    img = draw_target(target, px_per_m, margin_m)
    geo = target_geometry(target)
    edges = np.concatenate([geo.corners_m[:, 0], geo.corners_m[:, 1]]) + margin_m
    rounding = float(np.abs(np.round(edges * px_per_m) - edges * px_per_m).max() / px_per_m)
    if caption and margin_m * px_per_m >= 40:
        text = f"{caption}: {target.target_type}; print at 100 %, check a square with a ruler"
        scale = margin_m * px_per_m / 90.0
        cv2.putText(img, text, (int(margin_m * px_per_m), img.shape[0] - int(margin_m * px_per_m * 0.35)),
                    cv2.FONT_HERSHEY_SIMPLEX, scale, 96, max(1, int(scale * 2)), cv2.LINE_AA)
    h, w = img.shape
    return Printable(img, dpi, (w / px_per_m, h / px_per_m), rounding)


def save_printable(p: Printable, path: Path) -> None:
    """Write PNG or PDF carrying the DPI, so that it prints at true scale."""
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    im = Image.fromarray(p.image, mode="L")
    if path.suffix.lower() == ".pdf":
        im.save(path, "PDF", resolution=p.dpi)
    else:
        im.save(path, "PNG", dpi=(p.dpi, p.dpi))
