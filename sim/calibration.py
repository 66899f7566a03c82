"""Rendered calibration sessions: planar targets at known poses, with exact truth.

Kinds of session:
- ``intrinsics``: a board moved and tilted over the whole view, 2.5-4.5 m away,
  tilted up to 35 deg, some views partly outside the image, and (on request)
  the bad views real sessions contain: a bowed board, rolling-shutter shear of
  a moving board, motion blur, defocus;
- ``plumb``: a board hung plumb in front of the train (rows level, facing it);
- ``level``: a board lying level on the track bed ahead.

Every sample ray is traced through the distorted camera onto the (possibly
bowed, possibly moving) board and the printed target's texture is read there,
so distortion, pose and blur are in the pixels. Truth: camera, pitch, roll,
board pose (camera and level frames), every corner's pixel position.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from calib.camera import project_points, unproject_points_z1
from calib.level import R_level_cam, rays_level
from calib.targets import TargetGeometry, draw_target, printable_scale, target_geometry
from sim.rays import camera_rays_z1, downsample
from sim.rig import Rig
from sim.sensor import Sensor, apply_sensor, lens_blur_supersampled

__all__ = ["BoardPose", "Defects", "CalibView", "BoardTexture", "render_board_view", "session_views",
           "SESSION_KINDS", "HARD_CONDITIONS", "hard_view"]

SESSION_KINDS = ("intrinsics", "plumb", "level")
PLUMB_DISTANCE_M = (2.5, 4.5)  # close enough that the board's perspective shows its tilt


@dataclass(frozen=True)
class BoardPose:
    """``p_cam = R_cam_board @ p_board + t_cam_board_m`` (board frame: calib.targets)."""

    R_cam_board: np.ndarray
    t_cam_board_m: np.ndarray


@dataclass(frozen=True)
class Defects:
    """What can go wrong in a real capture (all zero: a clean view)."""

    bow_m: float = 0.0  # sag of the board's centre out of its plane (towards the camera when > 0)
    velocity_cam_mps: tuple = (0.0, 0.0, 0.0)  # board motion during the readout (rolling shutter)
    line_time_s: float = 30e-6  # readout time of one sensor row
    motion_blur_px: float = 0.0
    motion_blur_deg: float = 0.0
    defocus_sigma_px: float = 0.0

    @property
    def clean(self) -> bool:
        return self == Defects(line_time_s=self.line_time_s)

    def names(self) -> list[str]:
        out = []
        if self.bow_m:
            out.append("bowed")
        if any(self.velocity_cam_mps):
            out.append("rolling_shutter")
        if self.motion_blur_px:
            out.append("motion_blur")
        if self.defocus_sigma_px:
            out.append("defocus")
        return out


@dataclass(frozen=True)
class CalibView:
    pose: BoardPose
    defects: Defects = field(default_factory=Defects)
    light: float = 1.0  # illumination of the board (white paper at light 1 reads about 0.8)


class BoardTexture:
    """A printed target as a float32 texture at a resolution finer than the camera sees it."""

    def __init__(self, target, px_per_m: float = 4000.0, margin_m: float | None = None,
                 prefilter_texels: float = 2.0) -> None:
        self.target = target
        self.geometry: TargetGeometry = target_geometry(target)
        cell = self.geometry.corners_m[:, :2]
        spacing = np.min(np.diff(np.unique(np.round(cell[:, 0], 9)))) if len(cell) > 1 else 0.05
        self.px_per_m = printable_scale(target, px_per_m)
        m = margin_m if margin_m is not None else float(spacing)
        self.margin_m = round(m * self.px_per_m) / self.px_per_m  # margins of whole texels
        self.image = draw_target(target, self.px_per_m, self.margin_m).astype(np.float32) / 255.0
        if prefilter_texels > 0:
            # Band-limit the print before point-sampling it (0.5 mm at 4000 px/m): a
            # hard step sampled a few times per pixel loses its sub-pixel position.
            self.image = cv2.GaussianBlur(self.image, (0, 0), prefilter_texels)

    def board_to_texel(self, xy_board_m: np.ndarray) -> np.ndarray:
        return (xy_board_m + self.margin_m) * self.px_per_m - 0.5

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """x0, y0, x1, y1 of the printed sheet in the board frame."""
        w, h = self.geometry.size_m
        return -self.margin_m, -self.margin_m, w + self.margin_m, h + self.margin_m


def _bow(xy: np.ndarray, tex: BoardTexture, bow_m: float) -> np.ndarray:
    """Out-of-plane offset (board z, negative = towards the camera) of a bowed sheet."""
    if not bow_m:
        return np.zeros(xy.shape[:-1], dtype=xy.dtype)
    x0, y0, x1, y1 = tex.extent_m
    cx, cy, rx, ry = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2
    r2 = ((xy[..., 0] - cx) / rx) ** 2 + ((xy[..., 1] - cy) / ry) ** 2
    return (-bow_m * np.clip(1.0 - r2, 0.0, None)).astype(xy.dtype)


def _row_time_s(v_px: np.ndarray, height: int, line_time_s: float) -> np.ndarray:
    """Readout time of a row relative to the middle row (rolling shutter)."""
    return (v_px - (height - 1) / 2.0) * line_time_s


def trace_board(rig: Rig, view: CalibView, tex: BoardTexture, ss: int) -> tuple[np.ndarray, np.ndarray]:
    """Board-frame (x, y) hit by each sample ray and whether the sheet was hit.

    Returns ``(xy_board (H*ss, W*ss, 2) float32, on_sheet (H*ss, W*ss) bool)``.
    """
    d = camera_rays_z1(rig.camera, ss).astype(np.float64)
    R, t = view.pose.R_cam_board, np.asarray(view.pose.t_cam_board_m, dtype=np.float64)
    h_img = rig.camera.image_size_px[1]
    vel = np.asarray(view.defects.velocity_cam_mps, dtype=np.float64)
    v_px = (np.arange(d.shape[0]) + 0.5) / ss - 0.5
    t_rows = t[None, :] + _row_time_s(v_px, h_img, view.defects.line_time_s)[:, None] * vel[None, :]  # (Hs, 3)
    n = R[:, 2]
    zoff = np.zeros(d.shape[:2])
    for _ in range(3 if view.defects.bow_m else 1):  # fixed point onto the bowed sheet
        # plane z_board = zoff: n . (s d - t) = zoff
        s = ((t_rows @ n)[:, None] + zoff) / (d @ n)
        p = s[..., None] * d - t_rows[:, None, :]
        b = p @ R
        if not view.defects.bow_m:
            break
        zoff = _bow(b[..., :2], tex, view.defects.bow_m)
    x0, y0, x1, y1 = tex.extent_m
    on = (s > 0) & (b[..., 0] >= x0) & (b[..., 0] <= x1) & (b[..., 1] >= y0) & (b[..., 1] <= y1)
    return b[..., :2].astype(np.float32), on


def corner_truth(rig: Rig, view: CalibView, tex: BoardTexture) -> dict:
    """Pixel positions of every target corner in this view (with bow and rolling shutter)."""
    geo = tex.geometry
    pts = geo.corners_m.copy()
    pts[:, 2] = _bow(pts[:, :2], tex, view.defects.bow_m)
    R, t = view.pose.R_cam_board, np.asarray(view.pose.t_cam_board_m, dtype=np.float64)
    vel = np.asarray(view.defects.velocity_cam_mps, dtype=np.float64)
    h_img = rig.camera.image_size_px[1]
    p_cam = pts @ R.T + t
    q = project_points(rig.camera, p_cam)
    for _ in range(6):  # rolling shutter: the row that sees the corner fixes when it was seen
        if not vel.any():
            break
        dt = _row_time_s(q[:, 1], h_img, view.defects.line_time_s)
        q = project_points(rig.camera, p_cam + dt[:, None] * vel[None, :])
    w, h = rig.camera.image_size_px
    facing = (R[:, 2] @ (t + R @ np.array([*np.array(geo.size_m) / 2, 0.0]))) > 0
    inside = np.isfinite(q).all(axis=1) & (q[:, 0] >= 2) & (q[:, 0] <= w - 3) & (q[:, 1] >= 2) & (q[:, 1] <= h - 3)
    return {"ids": geo.corner_ids, "q_px": q, "visible": inside & facing}


def render_board_view(rig: Rig, view: CalibView, tex: BoardTexture, rng: np.random.Generator, *, ss: int = 3,
                      sensor: Sensor | None = None) -> tuple[np.ndarray, dict]:
    """Render one calibration capture. Returns ``(grey uint8 image, truth dict)``."""
    xy, on = trace_board(rig, view, tex, ss)
    texel = tex.board_to_texel(xy)
    albedo = cv2.remap(tex.image, texel[..., 0], texel[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    paper = 0.03 + 0.8 * albedo  # ink is not perfectly black, paper not perfectly white
    h_s, w_s = on.shape
    yy, xx = np.mgrid[0:h_s, 0:w_s].astype(np.float32)
    gradient = 1.0 + 0.08 * (xx / w_s - 0.5) - 0.05 * (yy / h_s - 0.5)
    background = 0.18 + 0.04 * np.sin(xx / (37.0 * ss)) * np.cos(yy / (53.0 * ss))
    radiance = np.where(on, paper * view.light * gradient, background).astype(np.float32)
    base = sensor or Sensor()
    radiance = downsample(lens_blur_supersampled(radiance, base.lens_psf_sigma_px, ss), ss)
    s = Sensor(**{**base.__dict__, "defocus_sigma_px": max(base.defocus_sigma_px, view.defects.defocus_sigma_px),
                  "motion_blur_px": view.defects.motion_blur_px or base.motion_blur_px,
                  "motion_blur_deg": view.defects.motion_blur_deg or base.motion_blur_deg})
    img = apply_sensor(radiance, s, rng)
    truth = corner_truth(rig, view, tex)
    return img, truth


# ----------------------------------------------------------------- poses


def _rot(axis: str, a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _pose_centred(R_cam_board: np.ndarray, centre_cam: np.ndarray, geo: TargetGeometry) -> BoardPose:
    c = np.array([geo.size_m[0] / 2, geo.size_m[1] / 2, 0.0])
    return BoardPose(R_cam_board, centre_cam - R_cam_board @ c)


def _intrinsics_view(rig: Rig, geo: TargetGeometry, rng: np.random.Generator, partial: bool,
                     tilt_deg: tuple = (10, 35), light: tuple = (0.8, 1.15)) -> CalibView:
    w, h = rig.camera.image_size_px
    m = -0.15 if partial else 0.2  # centre well inside, or beyond the border for partial views
    u = rng.uniform(m * w, (1 - m) * w) if not partial else rng.choice([rng.uniform(-0.1, 0.12), rng.uniform(0.88, 1.1)]) * w
    v = rng.uniform(0.15 * h, 0.85 * h) if not partial else rng.uniform(-0.05, 1.05) * h
    dist = rng.uniform(2.5, 4.5)
    ray = unproject_points_z1(rig.camera, [u, v])
    ray = ray / np.linalg.norm(ray)
    tilt = np.radians(rng.uniform(*tilt_deg))
    az = rng.uniform(0, 2 * np.pi)
    R = _rot("x", tilt * np.sin(az)) @ _rot("y", tilt * np.cos(az)) @ _rot("z", np.radians(rng.uniform(-15, 15)))
    return CalibView(_pose_centred(R, dist * ray, geo), light=rng.uniform(*light))


#: hard capture conditions of a whole board in view (what public Kalibr datasets hold):
#: board tilt range (deg), light range, sensor overrides
HARD_CONDITIONS = {
    "oblique": ((50, 62), (0.8, 1.1), {}),
    "dim": ((10, 35), (0.06, 0.12), {}),
    "raw16": ((10, 45), (0.15, 0.4), {"bits": 12, "gamma": 1.0}),
}


def hard_view(rig: Rig, geo: TargetGeometry, condition: str, rng: np.random.Generator) -> tuple[CalibView, Sensor]:
    """A view of the whole board under one of ``HARD_CONDITIONS`` and the sensor that takes it:
    ``oblique`` boards turned 50-62 deg; ``dim`` ones lit at 6-12 % (the noise of few electrons);
    ``raw16`` linear 12-bit data in a 16-bit file, underexposed (no gamma: raw sensor values)."""
    if condition not in HARD_CONDITIONS:
        raise ValueError(f"condition: must be one of {', '.join(HARD_CONDITIONS)}, got {condition!r}")
    tilt, light, sensor = HARD_CONDITIONS[condition]
    w, h = rig.camera.image_size_px
    while True:  # the whole board in view, clear of the borders
        view = _intrinsics_view(rig, geo, rng, partial=False, tilt_deg=tilt, light=light)
        R, t = view.pose.R_cam_board, view.pose.t_cam_board_m
        q = project_points(rig.camera, geo.corners_m @ R.T + t)
        if (q >= 12).all() and (q[:, 0] <= w - 13).all() and (q[:, 1] <= h - 13).all():
            return view, Sensor(**sensor)


def _bad(rng: np.random.Generator, kind: str) -> Defects:
    if kind == "bowed":
        return Defects(bow_m=rng.uniform(0.008, 0.02))
    if kind == "rolling_shutter":
        vx, vy = rng.normal(0, 1, 2)
        speed = rng.uniform(0.8, 1.6)
        return Defects(velocity_cam_mps=(speed * vx / np.hypot(vx, vy), speed * vy / np.hypot(vx, vy), 0.0))
    if kind == "motion_blur":
        return Defects(motion_blur_px=rng.uniform(6, 14), motion_blur_deg=rng.uniform(0, 180))
    return Defects(defocus_sigma_px=rng.uniform(2.0, 3.5))


def _level_frame_view(rig: Rig, geo: TargetGeometry, R_level_board: np.ndarray, centre_level: np.ndarray,
                      rng: np.random.Generator) -> CalibView:
    R_lc = R_level_cam(rig.pitch_rad, rig.roll_rad)
    R_cam_board = R_lc.T @ R_level_board
    return CalibView(_pose_centred(R_cam_board, R_lc.T @ centre_level, geo), light=rng.uniform(0.8, 1.1))


def _plumb_view(rig: Rig, geo: TargetGeometry, rng: np.random.Generator) -> CalibView:
    """Board hung plumb facing the train: its y axis is gravity, its rows level."""
    w, h = rig.camera.image_size_px
    ray = rays_level(rig.camera, [rng.uniform(0.3, 0.7) * w, rng.uniform(0.3, 0.7) * h], rig.pitch_rad, rig.roll_rad)
    dist = rng.uniform(PLUMB_DISTANCE_M[0], PLUMB_DISTANCE_M[1])
    yaw = np.radians(rng.uniform(-12, 12))
    x_axis = np.array([np.cos(yaw), 0.0, -np.sin(yaw)])
    y_axis = np.array([0.0, 1.0, 0.0])
    R_level_board = np.stack([x_axis, y_axis, np.cross(x_axis, y_axis)], axis=1)
    return _level_frame_view(rig, geo, R_level_board, dist * ray / np.hypot(ray[0], ray[2]), rng)


def _level_view(rig: Rig, geo: TargetGeometry, rng: np.random.Generator) -> CalibView:
    """Board lying on the track bed ahead (rail top level), its y axis pointing back to the camera."""
    w, h = rig.camera.image_size_px
    ray = rays_level(rig.camera, [rng.uniform(0.3, 0.7) * w, rng.uniform(0.55, 0.85) * h], rig.pitch_rad, rig.roll_rad)
    ray = ray * (rig.height_above_rail_m / ray[1])  # onto the rail-top plane
    yaw = np.radians(rng.uniform(-10, 10))
    x_axis = np.array([np.cos(yaw), 0.0, -np.sin(yaw)])
    z_axis = np.array([0.0, 1.0, 0.0])  # into the board = down into the ground
    y_axis = np.cross(z_axis, x_axis)
    R_level_board = np.stack([x_axis, y_axis, z_axis], axis=1)
    return _level_frame_view(rig, geo, R_level_board, ray, rng)


def session_views(rig: Rig, geo: TargetGeometry, kind: str, n: int, rng: np.random.Generator, *,
                  bad_views: int = 0, partial_fraction: float = 0.15) -> list[CalibView]:
    """Poses (and defects) for a session of ``n`` views; ``bad_views`` of them corrupt (intrinsics only)."""
    if kind not in SESSION_KINDS:
        raise ValueError(f"kind: must be one of {', '.join(SESSION_KINDS)}, got {kind!r}")
    if n < 1:
        raise ValueError(f"n: must be at least 1, got {n}")
    if kind == "plumb":
        return [_plumb_view(rig, geo, rng) for _ in range(n)]
    if kind == "level":
        return [_level_view(rig, geo, rng) for _ in range(n)]
    views = [_intrinsics_view(rig, geo, rng, partial=rng.uniform() < partial_fraction) for _ in range(n)]
    kinds = ("bowed", "rolling_shutter", "motion_blur", "defocus")
    for i, idx in enumerate(rng.choice(n, size=min(bad_views, n), replace=False)):
        v = views[idx]
        views[idx] = CalibView(v.pose, _bad(rng, kinds[i % len(kinds)]), v.light)
    return views


def view_truth(rig: Rig, view: CalibView, truth: dict, file: str) -> dict:
    """The truth record of one capture (one line of truth.jsonl)."""
    R_lc = R_level_cam(rig.pitch_rad, rig.roll_rad)
    return {
        "file": file,
        "camera": rig.as_dict(),
        "pose": {"R_cam_board": view.pose.R_cam_board, "t_cam_board_m": view.pose.t_cam_board_m,
                 "R_level_board": R_lc @ view.pose.R_cam_board, "t_level_board_m": R_lc @ view.pose.t_cam_board_m},
        "defects": view.defects.names(),
        "bow_m": view.defects.bow_m,
        "corners": {"ids": truth["ids"], "q_px": truth["q_px"], "visible": truth["visible"]},
    }


def write_session(out_dir, rig: Rig, target, kind: str, n_views: int, rng: np.random.Generator, *,
                  bad_views: int = 0, ss: int = 3, progress=None) -> list[dict]:
    """Render a calibration session into ``out_dir``: ``view_NNN.png`` and ``truth.jsonl``."""
    from pathlib import Path

    from sim.output import TruthWriter, write_image

    out = Path(out_dir)
    tex = BoardTexture(target)
    views = session_views(rig, tex.geometry, kind, n_views, rng, bad_views=bad_views)
    records = []
    with TruthWriter(out / "truth.jsonl") as tw:
        for i, view in enumerate(views):
            img, truth = render_board_view(rig, view, tex, rng, ss=ss)
            name = f"view_{i:03d}.png"
            write_image(out / name, img)
            rec = view_truth(rig, view, truth, name)
            rec["session"] = {"kind": kind, "target_type": target.target_type}
            tw.write(rec)
            records.append(rec)
            if progress:
                progress(i + 1, len(views))
    return records
