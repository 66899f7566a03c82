"""The camera rig a rendering is made with: intrinsics, pitch, roll, height.

The default rig (docs/synthetic-data.md): 1280x720, fx = fy = 2950 px (a
vertical field of view of about 14 deg, as the seed paper states; its 13 deg
horizontal figure cannot hold for the same square-pixel sensor), mild barrel
distortion, pitch 8 deg down, camera 3.5 m above the rail. With it an
adjacent train's window band is in view from about 15 to 45 m; longer ranges
need a smaller pitch (5 deg: about 45-100 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.camera import CameraModel
from calib.config.schema import Train

__all__ = ["Rig", "default_rig", "rig_from_train", "DEFAULT_CAMERA"]

DEFAULT_CAMERA = CameraModel(image_size_px=(1280, 720), fx=2950.0, fy=2950.0, cx=639.5, cy=359.5,
                             dist=(-0.08, 0.25, 0.0, 0.0, 0.0))


@dataclass(frozen=True)
class Rig:
    """A camera and how it sits: ``pitch_deg`` positive down, ``roll_deg`` positive right side down."""

    camera: CameraModel
    pitch_deg: float = 8.0
    roll_deg: float = 0.0
    height_above_rail_m: float = 3.5

    @property
    def pitch_rad(self) -> float:
        return float(np.radians(self.pitch_deg))

    @property
    def roll_rad(self) -> float:
        return float(np.radians(self.roll_deg))

    def as_dict(self) -> dict:
        c = self.camera
        return {"image_size": list(c.image_size_px), "fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy,
                "dist": list(c.dist), "pitch_deg": self.pitch_deg, "roll_deg": self.roll_deg,
                "height_above_rail_m": self.height_above_rail_m}


def default_rig(pitch_deg: float = 8.0, roll_deg: float = 0.0) -> Rig:
    return Rig(DEFAULT_CAMERA, pitch_deg=pitch_deg, roll_deg=roll_deg, height_above_rail_m=3.5)


def rig_from_train(train: Train) -> Rig:
    """The rig a train's config describes (its calibrated camera and measured or nominal pitch)."""
    if train.camera is None:
        raise ValueError(f"train {train.train_id!r} has no camera calibration")
    cam = train.camera.camera_model()
    m = train.mounting
    pitch = m.pitch_deg if m.pitch_deg is not None else m.nominal_pitch_deg
    roll = m.roll_deg if m.roll_deg is not None else 0.0
    return Rig(cam, pitch, roll, m.height_above_rail_m if m.height_above_rail_m is not None else 3.5)
