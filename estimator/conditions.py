"""What a frame's light is like: bright (daylight, a lit hall) or dark, and glare (pure: numpy; issue 18, item 5).

Stage: **frames**. The zone decisions (``estimator.zones``) report a zone ``clear`` only in
conditions the segmenter is shown to handle (its model card's ``conditions``): a segmenter
shown only on dark scenes (tunnels, night) must never call a daylight zone clear, since it
finds no train there (docs/estimator.md, "Zones"). And a frame blinded by glare (a
headlight, the sun) is not usable for ``clear`` whatever the segmenter.

The measures are deliberately coarse and cheap (a frame subsampled eight times): the
median grey level tells a lit scene from a dark one (tunnel and night renders have medians
of 5-35 of 255, daylight renders 65-120), and the share of saturated pixels tells glare.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CONDITIONS", "frame_conditions"]

CONDITIONS = ("dark", "bright")
BRIGHT_MEDIAN = 50  # grey level (0-255): a frame whose median is at least this is a bright scene
SATURATED = 250  # a pixel this bright or more is saturated
GLARE_SHARE = 0.08  # a frame with this share of saturated pixels or more is blinded (glare)
_STEP = 8  # pixels between the samples, each axis


def frame_conditions(image: np.ndarray) -> dict:
    """``{"light": "dark" | "bright", "median_level", "saturated_share", "glare"}`` of a frame (BGR or grey, uint8)."""
    sample = np.asarray(image)[::_STEP, ::_STEP]
    grey = sample.max(axis=2) if sample.ndim == 3 else sample  # the brightest channel: a colour light saturates it
    level = float(np.median(grey))
    saturated = float(np.mean(grey >= SATURATED))
    return {"light": "bright" if level >= BRIGHT_MEDIAN else "dark", "median_level": round(level, 1),
            "saturated_share": round(saturated, 4), "glare": saturated >= GLARE_SHARE}
