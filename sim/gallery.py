"""The pictures in docs/synthetic-data.md: one frame per preset, one capture per target type.

    .venv/bin/python -m sim.gallery docs/img
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from calib.config.files import load_target
from sim.calibration import BoardTexture, render_board_view, session_views
from sim.presets import preset_sequence
from sim.rig import default_rig
from sim.scene import TrainGeometry
from sim.sensor import Sensor
from sim.turnout import render_scene

TARGETS = ("checkerboard-9x6", "charuco-10x7", "aprilgrid-6x6")


def _small(img: np.ndarray) -> np.ndarray:
    return cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)


def make_gallery(out_dir: Path, fleet_dir: Path = Path("fleet_configs")) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    geom = TrainGeometry(window_height_m=0.793)
    for preset, pitch in (("parallel", 8.0), ("glare", 8.0), ("windows-only", 5.0), ("single-car", 5.0)):
        rig = default_rig(pitch)
        scene, sensor = preset_sequence(preset, rig, geom, 3, np.random.default_rng(1))[1]
        # sensor noise off: the pictures stay small; the data sets have it on
        frame = render_scene(rig, scene, np.random.default_rng(0), sensor=replace(sensor, noise=False))
        overlay = frame.image.copy()
        overlay[frame.mask > 0] = (0.5 * overlay[frame.mask > 0] + [0, 90, 0]).astype(np.uint8)
        both = np.vstack([_small(frame.image), _small(overlay)])
        path = out_dir / f"scene_{preset}.png"
        cv2.imwrite(str(path), both, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        written.append(path)
    rig = default_rig()
    for name in TARGETS:
        t = load_target(fleet_dir / "targets" / f"{name}.yaml").model
        tex = BoardTexture(t)
        for seed in range(50):  # a view with the whole board in the picture
            view = session_views(rig, tex.geometry, "intrinsics", 1, np.random.default_rng(seed), partial_fraction=0.0)[0]
            img, truth = render_board_view(rig, view, tex, np.random.default_rng(0), sensor=Sensor(noise=False))
            if truth["visible"].all():
                break
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        for q in truth["q_px"][truth["visible"]]:
            cv2.circle(img, (int(round(q[0] * 4)), int(round(q[1] * 4))), 12, (0, 0, 255), 2, cv2.LINE_AA, shift=2)
        path = out_dir / f"calib_{name}.png"
        cv2.imwrite(str(path), _small(img), [cv2.IMWRITE_PNG_COMPRESSION, 9])
        written.append(path)
    # pitch sessions: a board hung plumb, and a large mat laid level on the track bed
    from calib.config.schema import CheckerboardTarget

    boards = (("plumb", load_target(fleet_dir / "targets" / "aprilgrid-6x6.yaml").model),
              ("level", CheckerboardTarget(target_type="checkerboard", targetCols=7, targetRows=4,
                                           rowSpacingMeters=0.3, colSpacingMeters=0.3)))
    for kind, t in boards:
        tex = BoardTexture(t, px_per_m=1500.0 if kind == "level" else 4000.0)
        view = session_views(rig, tex.geometry, kind, 1, np.random.default_rng(1))[0]
        img, _ = render_board_view(rig, view, tex, np.random.default_rng(0), sensor=Sensor(noise=False))
        path = out_dir / f"pitch_{kind}.png"
        cv2.imwrite(str(path), _small(img), [cv2.IMWRITE_PNG_COMPRESSION, 9])
        written.append(path)
    return written


if __name__ == "__main__":
    for p in make_gallery(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/img")):
        print(p)
