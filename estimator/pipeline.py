"""The estimator: a frame in, every visible carriage's range per column out.

Per band instance from the segmenter (``estimator.segment``):

1. region of interest: the instance's box plus a margin; only it is linearized
   and sampled;
2. vertical direction: analytic, from the calibration (vertical world lines
   meet at the vertical vanishing point), checked against the image's
   near-vertical window edges once a frame (``estimator.vertical``);
3. sub-pixel upper and lower edges per column (``estimator.edges``), robust
   TLS lines in the undistorted image through one vanishing point on the
   horizon (``estimator.bandgeometry``);
4. window runs along the band: the columns between a car's windows keep
   their samples (the edge lines span them), columns hidden by an occluder
   (a gap far longer than the others) or clipped by the image border do not;
5. a first ranging: the stock (when the train may meet several,
   ``estimator.stock``), a band longer than the stock's cut in two (far cars
   merged), the rounded corners' pull on the edges removed and the lines
   refitted (``estimator.corners``);
6. ranges per column with sigmas, the side line, the median range.

Then neighbouring detections that are pieces of one car (a pillar in front)
are joined. A band cut by the image's top or bottom border along all its
length (that edge out of view: a near car's far end) cannot be ranged; when
its other edge is a window edge on the line of a ranged car's same edge (the
next car of that train) it is reported as ``unranged`` (outline and reason),
not dropped: the train is in view. ``estimator.runner`` runs frames
in worker processes.

``edge_method="seed"`` with ``range_model="approx"`` is the seed paper's
method as written (mask-contour edge points, lines fitted in the distorted
image, Hough vertical direction, ``D = H f / h``): the baseline of the benchmark.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from calib.level import project_level_points, rays_level
from calib.linefit import LineFit, fit_line_robust, fit_line_tls
from calib.ranging import range_approx_pinhole, vertical_direction_px
from estimator.bandgeometry import (
    MIN_EDGE_POINTS,
    BandLines,
    BandRanges,
    Calibration,
    band_ranges,
    fit_band_lines,
    side_line_of,
    undistort_with_steps,
)
from estimator.conditions import frame_conditions
from estimator.corners import WindowLayout, edge_cut_m, window_phase_m
from estimator.edges import band_columns, linearize_lut, locate_edges
from estimator.plausibility import Limits, TrackSides, edge_heights_above_rail_m, rejection, scaled_detection, windows_seen
from estimator.segment import (
    SECOND_LOOK_MAX_WIDTH_PX,
    Instance,
    Segmenter,
    brightest_channel,
    dark_band,
    merge_instances,
    split_instance,
)
from estimator.stock import (
    DECISION_CONFIDENCE,
    BandEvidence,
    StockCandidate,
    choose_stock,
)
from estimator.vertical import vertical_angle_from_image

__all__ = ["EDGE_METHODS", "RANGE_MODELS", "Estimator", "EstimatorSettings", "FrameResult"]

RANGE_MODELS = ("exact", "approx")
EDGE_METHODS = ("subpixel", "seed")
ROI_MARGIN_PX = 8  # and the segmenter's edge tolerance beyond it
# The corner model's uncertainty (benchmarks/README.md, the "sigmas honest" target): the blur it assumes is the lower
# quartile of the band's own step fits (hundreds of them on a near band), so it is known to a few per
# cent; what the model itself gets wrong (its share of the pull) matters more, and most far off.
CORNER_BLUR_REL_SIGMA = 0.05  # relative error of the blur the corner model assumes
CORNER_MODEL_REL_SIGMA = 0.35  # relative error of the predicted pull itself
CORNER_PHASE_SIGMA_PX = 0.5  # error of where it puts the windows, in columns
# What the corner model leaves repeats with the windows; where a band spans many narrow ones (seen at a
# grazing angle) that pattern is not counted as noise in the lines' covariance (bandgeometry._periodic_design)
PERIODIC_MIN_WINDOWS = 3
PERIODIC_MAX_PITCH_PX = 12
CAR_LENGTH_TOL = 0.15  # a band this much longer than the stock's holds more than one car
CAR_GAP_MIN_M = 1.5  # the dark stretch between two cars' bands is longer (about 4 m on metro stock)
CAR_GAP_DARK_REL = 0.25  # ... and darker than this share of the band's median light, edges or not
FRAGMENT_OFFSET_M = 0.5  # two pieces of one car lie on one side line within this
MAX_CAR_SPLITS = 3
SECOND_LOOK_HEIGHT_TOL_M = 0.75  # a band the second look found has its windows' lower edge this near the stock's height
# ... and lies where a whole car's band would be at most this wide in the image (the second look is for far
# cars the network misses, at most SECOND_LOOK_MAX_WIDTH_PX wide; where a car would span more, the network
# has seen such cars, and a narrow lit blob there is a lamp or a sign, or a car's sliver left to the network)
SECOND_LOOK_CAR_MAX_WIDTH_PX = 2 * SECOND_LOOK_MAX_WIDTH_PX
DEFAULT_BLUR_PX = 0.8  # a straight edge's blur where no step fit gives one
CUT_EDGE_RMS_PX = 0.5  # the one visible edge of a band cut by the border lies on a line within this
CUT_EDGE_MATCH_PX = 2.0  # ... and on the same edge's line of a ranged car of its train within this
DARK_BAND_REF = 1.1  # a dark band is ranged on this much of its surroundings' median level less its own
VERTICAL_CHECK_DEG = 2.0  # warn when the image's verticals disagree with the calibration by more
VERTICAL_CHECK_EVERY = 25  # frames (by their index in the run) between two checks: a mounting moves slowly
VERTICAL_CHECK_TRIES = 3  # bands of a checked frame the check is tried on, in the frame's order, at most


@dataclass(frozen=True)
class EstimatorSettings:
    calibration: Calibration
    stocks: tuple[StockCandidate, ...]
    response_gamma: float = 2.2
    range_model: str = "exact"
    edge_method: str = "subpixel"
    min_contrast: float = 0.04  # linear step height of a window edge, as a fraction of full scale
    check_vertical: bool = True
    camera_height_above_rail_m: float | None = None  # the train's mounting.height_above_rail_m (the height check needs it)
    camera_height_std_m: float = 0.05  # mounting.height_above_rail_std_m: the camera's bounce in service
    max_lateral_offset_m: float = 8.0  # the train config's: no track (no target's side) lies farther left or right
    pitch_in_service_std_deg: float = 0.1  # mounting.pitch_in_service_std_deg: the body's pitch on its suspension
    max_track_heading_deg: float = 8.0  # the train config's: the steepest a track in the area may diverge from ours
    line: TrackSides | None = None  # the line's tracks seen from the camera: the lateral check's (plausibility)
    max_candidates: int = 12  # instances a frame examines, best scores first: a frame's time is bounded whatever it holds

    def __post_init__(self):
        if self.range_model not in RANGE_MODELS:
            raise ValueError(f"range_model: must be one of {', '.join(RANGE_MODELS)}, got {self.range_model!r}")
        if self.edge_method not in EDGE_METHODS:
            raise ValueError(f"edge_method: must be one of {', '.join(EDGE_METHODS)}, got {self.edge_method!r}")
        if not self.stocks:
            raise ValueError("stocks: at least one target stock is needed")
        if self.max_candidates < 1:
            raise ValueError(f"max_candidates: must be at least 1, got {self.max_candidates}")

    @property
    def limits(self) -> Limits:
        """Where a target's band can be (``estimator.plausibility``)."""
        return Limits(self.camera_height_above_rail_m, self.camera_height_std_m, self.max_lateral_offset_m,
                      float(np.radians(self.pitch_in_service_std_deg)), float(np.radians(self.max_track_heading_deg)),
                      self.line)


class FrameResult(NamedTuple):
    """One frame's ranged bands (``detections``), warnings, bands in view that could not be ranged, and
    bands ranged but rejected as implausible (``rejected``: outline, check, reason)."""

    detections: list[dict]
    warnings: list[str]
    unranged: list[dict]
    rejected: list[dict]
    capped: dict | None = None  # {"candidates": n, "examined": k} when the frame held more instances than it examined
    budget: dict | None = None  # {"candidates": n, "examined": k} when a live frame's time budget ran out
    conditions: dict | None = None  # the frame's light and glare (estimator.conditions)
    lean_check: dict | None = None  # {"seen_deg", "expected_deg"}: the windows' verticals checked in this frame

    def record(self, **fields) -> dict:
        """The frame's JSON object (docs/estimator.md): ``fields`` (frame, source, time) and the results."""
        out = {**fields, "detections": self.detections, "unranged": self.unranged, "rejected": self.rejected,
               "warnings": self.warnings}
        for key in ("capped", "budget", "conditions", "lean_check"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return out


@dataclass(frozen=True)
class _CutBand:
    """A band cut by the image border along all its length: its entry and its visible edge's points."""

    entry: dict  # the frame's ``unranged`` object
    edge: str  # "v_top" or "v_bottom": the edge in view
    points: np.ndarray  # (N, 2) that edge's points (pixels)

    def on_edge_of(self, det: dict) -> bool:
        """Whether the visible edge continues the same edge of a ranged detection (the next car of its train)."""
        s = det["samples"]
        if len(s) < 2:
            return False
        line = fit_line_tls(np.array([[x["u"], x[self.edge]] for x in s]))
        if not line:
            return False
        return bool(np.median(np.abs((self.points - line.point) @ line.normal)) <= CUT_EDGE_MATCH_PX)


@dataclass(frozen=True)
class _CarGap:
    """The band holds two cars: cut it at frame column ``u``; ``inliers``: its first look's (top, bottom)."""

    u: int
    inliers: tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class _EdgeColumns:
    """What the corner model needs of a band's edge samples (frame columns)."""

    u: np.ndarray  # every sampled column (frame columns, consecutive)
    level: np.ndarray  # linear brightness at mid-height there
    lit: np.ndarray  # a window there (not a gap between windows)
    q_top: np.ndarray  # (N, 2) upper edge points (distorted pixels) the top line was fitted to
    q_bottom: np.ndarray
    blurs_px: np.ndarray  # the step fits' blur (sigma) at the edge points, top then bottom
    ideal_px: np.ndarray  # (N_top + N_bottom, 2) the edge points undistorted (ideal pixels), top then bottom
    ideal_step_px: np.ndarray  # (N_top + N_bottom, 2) their move per pixel moved along the vertical (ideal pixels)
    # the points a first look at the whole band kept, (top, bottom), when this is a part of it: the
    # part's own first look starts from them instead of a least-median search
    start: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def blur_px(self) -> float:
        """A straight edge's blur: the lower quartile of the step fits' (corner columns blur more)."""
        return float(np.percentile(self.blurs_px, 25)) if len(self.blurs_px) else DEFAULT_BLUR_PX

    def joined(self, other: _EdgeColumns) -> _EdgeColumns:
        """The edge columns of two pieces of one band (``other`` to the right), the columns between them dark."""
        gap = np.arange(self.u[-1] + 1, other.u[0], dtype=self.u.dtype)
        cat = lambda *parts: np.concatenate(parts)
        return _EdgeColumns(cat(self.u, gap, other.u),
                            cat(self.level, np.zeros(len(gap), self.level.dtype), other.level),
                            cat(self.lit, np.zeros(len(gap), bool), other.lit),
                            cat(self.q_top, other.q_top), cat(self.q_bottom, other.q_bottom),
                            *(cat(a[:len(self.q_top)], b[:len(other.q_top)], a[len(self.q_top):], b[len(other.q_top):])
                              for a, b in ((self.blurs_px, other.blurs_px), (self.ideal_px, other.ideal_px),
                                           (self.ideal_step_px, other.ideal_step_px))))

    def within(self, u0: int, u1: int, inliers: tuple[np.ndarray, np.ndarray] | None = None) -> _EdgeColumns:
        """The edge columns of frame columns ``u0 <= u < u1`` (a part of the band cut at a gap between cars).

        ``inliers``: the whole band's first-look inliers (top, bottom); the
        part keeps those of its points as its ``start`` where they are most
        of them (else its own first look searches afresh).
        """
        col = (self.u >= u0) & (self.u < u1)
        top = (self.q_top[:, 0] >= u0) & (self.q_top[:, 0] < u1)
        bot = (self.q_bottom[:, 0] >= u0) & (self.q_bottom[:, 0] < u1)
        start = None
        if inliers is not None:
            start = (inliers[0][top], inliers[1][bot])
            if any(s.size == 0 or s.mean() < 0.5 for s in start):
                start = None
        return _EdgeColumns(self.u[col], self.level[col], self.lit[col], self.q_top[top], self.q_bottom[bot],
                            *(a[np.r_[top, bot]] for a in (self.blurs_px, self.ideal_px, self.ideal_step_px)), start)


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges of the True runs of a 1-D bool array."""
    d = np.diff(np.r_[0, flags.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _gaps(runs: list[tuple[int, int]]) -> list[int]:
    """Lengths of the gaps between consecutive runs."""
    return [b0 - a1 for (_, a1), (b0, _) in zip(runs, runs[1:])]


def _keep_columns(u: np.ndarray, window: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]], bool]:
    """Which band columns get a sample: from the first window to the last, minus occluded gaps.

    Returns the mask over ``u``, the window runs (index ranges) and whether a
    gap was taken for an occlusion.
    """
    # one column between two window columns is a mullion or a failed fit, not a gap between windows
    window = window | np.r_[False, window[:-2] & window[2:], False] if len(window) > 2 else window
    runs = _runs(window)
    keep = np.zeros(len(u), bool)
    if not runs:
        return keep, runs, False
    gaps = _gaps(runs)
    widths = [b - a for a, b in runs]
    occluded = False
    keep[runs[0][0]:runs[-1][1]] = True
    if gaps:
        typical_gap = float(np.median(gaps))
        typical_width = float(np.median(widths))
        for (_, a1), (b0, _), g in zip(runs, runs[1:], gaps):
            if g >= 4 and g > max(3.0 * typical_gap, 2.0 * typical_width):
                keep[a1:b0] = False
                occluded = True
    return keep, runs, occluded


def _along_band_m(unit: BandRanges, height_m: float) -> np.ndarray | None:
    """Each sample's position (m) along the side line from the first one; None unless it moves one way."""
    s_m = (unit.p_xz_m - unit.p_xz_m[0]) @ unit.side.direction * height_m
    step = np.diff(s_m)
    return s_m if np.all(step > 0) or np.all(step < 0) else None


def _at_window_height(cal: Calibration, unit: BandRanges, stock: StockCandidate, height_m: float,
                      camera_height_m: float | None) -> bool:
    """Do the band's lower edge's rays, at its range, meet the height above the rail of the stock's windows?

    What tells a far car seen along its side (one lit parallelogram) from a
    lamp of the same size in the image: ranged as a band, a lamp near the
    horizon puts its "windows" a metre or more too high. Unknown heights:
    no. (A first look, before the corner model; every band passes the
    plausibility checks after it.)
    """
    if camera_height_m is None or stock.window_bottom_above_rail_m is None:
        return False
    rng = np.hypot(unit.p_xz_m[:, 0], unit.p_xz_m[:, 1]) * height_m
    bottom_m = float(np.median(edge_heights_above_rail_m(cal, unit.u, unit.v_bottom, rng, camera_height_m)))
    return abs(bottom_m - stock.window_bottom_above_rail_m) <= SECOND_LOOK_HEIGHT_TOL_M


def whole_band_width_px(cal: Calibration, unit: BandRanges, stock: StockCandidate, height_m: float,
                        camera_height_m: float, max_heading_rad: float) -> float | None:
    """How wide in the image a whole car's band of ``stock`` would be where this band lies (None: unknown).

    The band's place: its samples' median ground point at ``height_m``; the
    car's band (``stock.band_length_m``, first window to last) centred there
    at the height of its windows, along the band's side line, whose heading
    is held within ``max_heading_rad`` of the camera's axis (a track beside
    ours or diverging from it: a narrow band's heading is poorly measured).
    Its width in columns; infinite where an end would lie behind the camera.
    """
    if stock.band_length_m is None or stock.window_bottom_above_rail_m is None:
        return None
    x, z = np.median(unit.p_xz_m, axis=0) * height_m
    dx, dz = unit.side.direction
    if dz < 0:
        dx, dz = -dx, -dz
    h = float(np.clip(np.arctan2(dx, dz), -max_heading_rad, max_heading_rad))
    y = camera_height_m - stock.window_bottom_above_rail_m - height_m / 2  # level Y is down
    half = stock.band_length_m / 2 * np.array([np.sin(h), 0.0, np.cos(h)])
    mid = np.array([x, y, z])
    q = project_level_points(cal.camera, np.stack([mid - half, mid + half]), cal.pitch_rad, cal.roll_rad)
    width = abs(float(q[0, 0] - q[1, 0]))
    return width if np.isfinite(width) else float("inf")


def _rejected_entry(det: dict, check: str, reason: str) -> dict:
    """The frame's ``rejected`` object of a ranged band that failed a plausibility check."""
    return {"id": 0, "score": det["score"], "polygon": det["polygon"], "range_m": det["range_m"], "check": check,
            "reason": reason}


def _cut_band(inst: Instance, edges: _EdgeColumns, height: int) -> _CutBand | None:
    """A band cut by the image's top or bottom border, or None.

    The band reaches that border, and its other edge is a window edge: at
    least ``MIN_EDGE_POINTS`` points on one line (not a lamp's or a
    headlight's blob that touches the border). Its outline runs along that
    edge's line, over the columns of its points, to the border.
    """
    _, v0, _, v1 = inst.box
    for cut, q in (("top", edges.q_bottom), ("bottom", edges.q_top)):
        if (v0 <= 0 if cut == "top" else v1 >= height) and len(q) >= MIN_EDGE_POINTS:
            fit = fit_line_robust(q, min_inliers=MIN_EDGE_POINTS)
            if not fit or fit.rms > CUT_EDGE_RMS_PX or abs(fit.direction[0]) < 1e-6:
                continue
            ends = np.array([q[fit.inliers, 0].min() - 0.5, q[fit.inliers, 0].max() + 0.5])
            on_line = fit.point[1] + (ends - fit.point[0]) * fit.direction[1] / fit.direction[0]
            border = -0.5 if cut == "top" else height - 0.5
            polygon = [(ends[0], border), (ends[1], border), (ends[1], on_line[1]), (ends[0], on_line[0])]
            entry = {"id": 0, "score": round(float(inst.score), 3),
                     "polygon": [[round(float(a), 1), round(float(b), 1)] for a, b in polygon],
                     "reason": f"{cut} edge out of view"}
            return _CutBand(entry, "v_bottom" if cut == "top" else "v_top", q[fit.inliers])
    return None


def _extend_to_border(u, keep, runs, width: int):
    """Add the columns between the outermost window and the image border when the next window is beyond it.

    That is when the stretch is no longer than the band's gaps between
    windows there (half as long again as the gap at that end, or as the
    median gap if longer: the gaps grow towards the camera): its edges are
    the band's, and the truth counts them.
    """
    gaps = _gaps(runs)
    if not gaps:
        return u, keep
    typical = float(np.median(gaps))
    keep = keep.copy()
    left = right = np.zeros(0, u.dtype)
    if u[runs[0][0]] <= 1.5 * max(typical, gaps[0]):
        keep[:runs[0][0]] = True
        left = np.arange(0, u[0], dtype=u.dtype)
    if width - 1 - u[runs[-1][1] - 1] <= 1.5 * max(typical, gaps[-1]):
        keep[runs[-1][1]:] = True
        right = np.arange(u[-1] + 1, width, dtype=u.dtype)
    return (np.concatenate([left, u, right]),
            np.concatenate([np.ones(len(left), bool), keep, np.ones(len(right), bool)]))


class Estimator:
    """Ranges the bands of one camera's frames (see the module docstring)."""

    def __init__(self, settings: EstimatorSettings, segmenter: Segmenter) -> None:
        self.settings = settings
        self.segmenter = segmenter
        self._lut = linearize_lut(settings.response_gamma)
        self._lean_check = None  # the frame's check of the verticals, once one was made
        self._check_tries = 0  # ... and the bands it may still be tried on
        self._corner_model = any(c.has_window_layout for c in settings.stocks)
        self._edge_tolerance_px = int(getattr(segmenter, "edge_tolerance_px", 0))  # how coarse its masks are
        self._weights = np.float32([0.114, 0.587, 0.299])  # BGR luma weights, applied to linear values

    # ------------------------------------------------------------ frame

    def process(self, image_bgr: np.ndarray) -> FrameResult:
        """Detections and unranged bands (the JSON-ready objects of docs/estimator.md) and warnings of one frame."""
        return self.range(image_bgr, self.segment(image_bgr))

    def segment(self, image_bgr: np.ndarray) -> list[Instance]:
        """The segmenter's band instances of a frame (the first half of ``process``; thread-safe)."""
        cam = self.settings.calibration.camera
        h, w = image_bgr.shape[:2]
        if (w, h) != tuple(cam.image_size_px):
            raise ValueError(f"image size {w}x{h} differs from the calibration's {cam.image_size_px[0]}x{cam.image_size_px[1]}")
        return self.segmenter.segment(image_bgr)

    def range(self, image_bgr: np.ndarray, instances: list[Instance], deadline: float | None = None,
              moving: bool = False, line: TrackSides | None = None, frame: int | None = None) -> FrameResult:
        """The frame's results from its instances (the second half of ``process``).

        ``moving``: the camera train moves, and ``line`` is the line seen from where it was at this frame (None:
        not known, and the bands are checked without the line) instead of ``settings.line``.

        ``deadline`` (a ``time.perf_counter()`` value; live frames only): the instances are examined best
        scored first, and none but the best is begun after it; the frame then records ``budget``
        (candidates, examined). The budget is checked between candidates: one candidate's ranging (its
        cuts between cars included) is not interrupted.
        Without one every instance is examined (file runs: the same results whatever the machine's load).
        ``frame``: the frame's index in its run. The windows' verticals are checked against the calibration's
        pitch and roll in the frames whose index is a multiple of ``VERTICAL_CHECK_EVERY`` (every frame
        without one), so that a frame's results depend on that frame alone, not on the frames this
        estimator ranged before it (in another worker process, or before a resumed run).
        """
        warnings: list[str] = []
        found, unranged = [], []
        self._lean_check = None
        self._check_tries = VERTICAL_CHECK_TRIES if frame is None or frame % VERTICAL_CHECK_EVERY == 0 else 0
        cap = self.settings.max_candidates
        capped = None
        if len(instances) > cap:  # a frame full of lamps and signs: its best-scored candidates only
            capped = {"candidates": len(instances), "examined": cap}
            warnings.append(f"{len(instances)} candidate bands: the {cap} best scored examined, the rest not")
            instances = sorted(instances, key=lambda i: -i.score)[:cap]
        budget = None
        # widest first (the verticals' check takes the first band); against a deadline, best scored first, and
        # the best one whatever the time (a frame whose segmentation took the budget still reports its best band)
        order = sorted(instances, key=(lambda i: -i.score) if deadline is not None else (lambda i: i.box[0] - i.box[2]))
        for k, inst in enumerate(order):
            if deadline is not None and k >= 1 and time.perf_counter() > deadline:
                budget = {"candidates": len(order), "examined": k}
                warnings.append(f"frame time budget spent: {k} of {len(order)} candidate bands examined")
                break
            got, cut, warn = self._instance(image_bgr, inst, MAX_CAR_SPLITS)
            warnings += warn
            found += got
            unranged += cut
        found = self._merge_fragments(image_bgr, found)
        detections, rejected = [], []
        limits = self.settings.limits if not moving else dataclasses.replace(self.settings.limits, line=line)
        for det, *_ in found:
            why = self._rejection(det, limits)
            if why is not None:
                rejected.append(_rejected_entry(det, *why))
                continue
            det["id"] = len(detections)
            detections.append(det)
        # a cut band counts when it is the next car of a ranged one's train (not a lit body's edge, a lamp)
        unranged = sorted((c.entry for c in unranged if any(c.on_edge_of(d) for d in detections)),
                          key=lambda b: b["polygon"][0][0])
        for k, band in enumerate(unranged):
            band["id"] = len(detections) + k  # ids are the frame's: ranged, unranged and rejected bands apart
        for k, band in enumerate(rejected):
            band["id"] = len(detections) + len(unranged) + k
        return FrameResult(detections, warnings, unranged, rejected, capped, budget, frame_conditions(image_bgr),
                           self._lean_check)

    def _rejection(self, det: dict, limits) -> tuple[str, str] | None:
        """The plausibility checks' verdict (``estimator.plausibility``): with several stocks, a band is
        rejected only when it fails them as every stock (its ranges scaled by each one's window height);
        the reason given is the chosen stock's."""
        s = self.settings
        chosen = self._stock_by_id(det["stock"])
        why = rejection(det, chosen, s.calibration, limits)
        if why is None or len(s.stocks) == 1:
            return why
        for other in s.stocks:
            if other is not chosen and rejection(scaled_detection(det, other.window_height_m / chosen.window_height_m),
                                                 other, s.calibration, limits) is None:
                return None
        return why

    # ------------------------------------------------- cars and pieces

    def _stock_by_id(self, stock_id: str) -> StockCandidate:
        return next(c for c in self.settings.stocks if c.stock_id == stock_id)

    def _merge_fragments(self, image_bgr, found: list):
        """Join neighbouring detections that are pieces of one car (split by a pillar or a dark window).

        Two pieces are one car when their ground points lie on one side line
        and together span no more than the stock's band length.
        """
        found = sorted(found, key=lambda x: x[0]["samples"][0]["u"])
        i = 0
        while i < len(found) - 1:
            (da, ia, ea), (db, ib, eb) = found[i], found[i + 1]
            if ea is not None and eb is not None and self._one_car(da, db):
                union = merge_instances(ia, ib, image_bgr.shape[:2])
                if union is not None:
                    edges = ea.joined(eb)  # the pieces' edge points serve: no second look at the image
                    det = self._band(union, edges, image_bgr.shape, False)
                    if isinstance(det, dict):
                        found[i:i + 2] = [(det, union, edges)]
                        continue
            i += 1
        return found

    def _one_car(self, da: dict, db: dict) -> bool:
        if da["stock"] != db["stock"] or "side_line" not in da:
            return False
        length = self._stock_by_id(da["stock"]).band_length_m
        if length is None:
            return False
        h = np.radians(da["side_line"]["heading_deg"])
        d = np.array([np.sin(h), np.cos(h)])
        p0 = np.array([da["side_line"]["x_m"], da["side_line"]["z_m"]])
        pts = np.array([[s["x_m"], s["z_m"]] for s in da["samples"] + db["samples"]]) - p0
        along = pts @ d
        off_b = np.abs(pts[len(da["samples"]):] @ np.array([-d[1], d[0]]))
        return bool(np.ptp(along) <= (1.0 + CAR_LENGTH_TOL) * length and np.median(off_b) <= FRAGMENT_OFFSET_M)

    def _car_gap(self, unit: BandRanges, stock: StockCandidate, edges: _EdgeColumns, height: float) -> int | None:
        """Frame column of the gap between two cars when one band holds two (far cars whose blobs merged).

        A band longer than the stock's band length is cut at its longest
        dark stretch, if that stretch is longer than a gap between windows.
        """
        length = stock.band_length_m
        s_m = _along_band_m(unit, height) if len(unit.u) >= 4 else None
        if length is None or s_m is None:
            return None
        s_m = np.abs(s_m)
        inside = (edges.u >= unit.u[0]) & (edges.u <= unit.u[-1])
        cols, lit, level = edges.u[inside], edges.lit[inside], edges.level[inside]
        if lit.any():  # far off, the gap between two cars is a dip of the light more than a loss of the edges
            lit = lit & (level >= CAR_GAP_DARK_REL * float(np.median(level[lit])))
        runs = _runs(lit)
        if len(runs) < 2:
            return None
        at = lambda c: float(np.interp(c, unit.u, s_m))
        if at(cols[runs[-1][1] - 1]) - at(cols[runs[0][0]]) <= (1.0 + CAR_LENGTH_TOL) * length:
            return None
        gaps = [(at(cols[b0]) - at(cols[a1 - 1]), a1, b0) for (_, a1), (b0, _) in zip(runs, runs[1:])]
        g, a1, b0 = max(gaps)
        window_gap = (stock.window_pitch_m or 0.0) - (stock.window_width_m or 0.0)
        if g < max(CAR_GAP_MIN_M, 2.0 * window_gap):
            return None
        return int(round((cols[a1 - 1] + cols[b0]) / 2))

    # --------------------------------------------------------- instance

    def _roi(self, image_bgr: np.ndarray, inst: Instance):
        H, W = image_bgr.shape[:2]
        u0, v0, u1, v1 = inst.box
        m = ROI_MARGIN_PX + self._edge_tolerance_px
        a0, b0 = max(u0 - m, 0), max(v0 - m, 0)
        a1, b1 = min(u1 + m, W), min(v1 + m, H)
        roi = image_bgr[b0:b1, a0:a1]
        mask = np.zeros(roi.shape[:2], bool)
        mask[v0 - b0:v1 - b0, u0 - a0:u1 - a0] = inst.mask
        return roi, mask, (a0, b0)

    def _linear(self, roi: np.ndarray) -> np.ndarray:
        lin = cv2.LUT(roi, self._lut) if roi.ndim == 2 else cv2.transform(cv2.LUT(roi, self._lut), self._weights[None, :])
        return np.ascontiguousarray(lin.reshape(roi.shape[:2]), dtype=np.float32)

    def _instance(self, image_bgr: np.ndarray, inst: Instance, splits: int, edges: _EdgeColumns | None = None):
        """``([(detection, instance, edges), ...], [_CutBand, ...], warnings)``.

        Usually one detection; more when the band holds several cars. The
        parts of a band cut between cars keep the band's edge points
        (``edges``): the image is looked at once.
        """
        warnings = []
        if edges is None:
            edges, got, warnings = self._edge_columns(image_bgr, inst)
            if edges is None:
                return ([(got, inst, None)] if got is not None else []), [], warnings
        got = self._band(inst, edges, image_bgr.shape, splits > 0)
        if isinstance(got, _CarGap):
            out, cut = [], []
            for part in split_instance(inst, got.u, image_bgr.shape[:2]):
                if part is not None:
                    more, more_cut, warn = self._instance(image_bgr, part, splits - 1,
                                                          edges.within(part.box[0], part.box[2], got.inliers))
                    out += more
                    cut += more_cut
                    warnings += warn
            return out, cut, warnings
        if got is None:
            band = _cut_band(inst, edges, image_bgr.shape[0])
            return [], ([band] if band else []), warnings
        return [(got, inst, edges)], [], warnings

    def _edge_columns(self, image_bgr: np.ndarray, inst: Instance):
        """``(_EdgeColumns | None, seed detection | None, warnings)``: the band's edge points, from the image."""
        s = self.settings
        cal = s.calibration
        H_img = image_bgr.shape[0]
        roi, mask, (ou, ov) = self._roi(image_bgr, inst)
        cols, top, bottom = band_columns(mask)
        if len(cols) < 2:
            return None, None, []
        u = cols + ou  # frame columns
        # analytic vertical direction, at a few points along the band, interpolated
        probe = np.linspace(0, len(u) - 1, min(len(u), 5)).astype(int)
        d = vertical_direction_px(cal.camera, np.stack([u[probe], (top[probe] + bottom[probe]) / 2 + ov], -1),
                                  cal.pitch_rad, cal.roll_rad)
        slope = np.interp(np.arange(len(u)), probe, d[:, 0] / d[:, 1])
        warnings = []
        seen_deg = None
        # the check needs one band of a checked frame (the first of the frame's order it can be made on, of its
        # first VERTICAL_CHECK_TRIES: 1-6 ms each): pitch and roll are the camera's, not the band's
        check = s.check_vertical and self._lean_check is None and self._check_tries > 0
        if check or s.edge_method == "seed":
            gray_roi = cv2.cvtColor(roi, cv2.COLOR_BGR2GRAY) if roi.ndim == 3 else roi
            seen_deg, n_seg = vertical_angle_from_image(gray_roi, mask, inst.polygon_px - [ou, ov])
            self._check_tries -= check
            expected_deg = float(np.degrees(np.arctan(np.median(slope))))
            if check and seen_deg is not None and n_seg >= 3:
                self._lean_check = {"seen_deg": round(seen_deg, 2), "expected_deg": round(expected_deg, 2)}
                if abs(seen_deg - expected_deg) > VERTICAL_CHECK_DEG:
                    warnings.append(f"band at u={u[0]}..{u[-1]}: window edges lean {seen_deg:+.1f} deg, the calibration "
                                    f"says {expected_deg:+.1f} deg (check pitch and roll)")
        if s.edge_method == "seed":
            return None, self._seed(inst, u, top + ov, bottom + ov, seen_deg, slope, H_img), warnings
        lin = self._linear(roi)
        if dark_band(lin, mask):
            # windows darker than the body (by day): ranged on the light they lack, the body's level less theirs,
            # so that what follows sees bright windows on a dark body (a step's centre is the same either way)
            lin = np.maximum(np.float32(DARK_BAND_REF) * np.float32(np.median(lin[~mask])) - lin, np.float32(0.0))
        raw_max = brightest_channel(roi)
        e = locate_edges(lin, raw_max, cols.astype(np.float64), top - 0.5, bottom + 0.5, slope, min_contrast=s.min_contrast,
                         search_px=self._edge_tolerance_px)
        # where the mask reaches the image border the band goes on beyond it: that edge is out of view
        # (a coarse mask's search would take a rise inside the band for it)
        ok_top = e.ok_top & (top + ov > 0)
        ok_bottom = e.ok_bottom & (bottom + ov < H_img - 1)
        q_top = np.stack([e.u_top + ou, e.v_top + ov], -1)[ok_top]
        q_bot = np.stack([e.u_bottom + ou, e.v_bottom + ov], -1)[ok_bottom]
        window = ok_top | ok_bottom
        if window.any():  # a window's side edge is where its light falls to half
            window |= e.level_mid >= 0.5 * float(np.median(e.level_mid[window]))
        blurs = np.r_[e.blur_top[ok_top], e.blur_bottom[ok_bottom]]
        q_both = np.concatenate([q_top, q_bot])
        ideal, step = undistort_with_steps(cal, q_both, np.interp(q_both[:, 0], u, slope))  # du/dv of the vertical
        edges = _EdgeColumns(u, e.level_mid, window, q_top, q_bot, blurs, ideal, step)
        return edges, None, warnings

    def _band(self, inst: Instance, edges: _EdgeColumns, image_shape, may_split: bool):
        """The detection (or ``_CarGap``, or None) from a band's edge points."""
        H_img, W_img = image_shape[:2]
        # a first look when the corner model will refit the lines (then through one vanishing point)
        n_top = len(edges.q_top)
        lines = fit_band_lines(self.settings.calibration, edges.ideal_px[:n_top], edges.ideal_px[n_top:],
                               joint=not self._corner_model, start=edges.start, undistorted=True)
        if not lines:
            return None
        keep, runs, occluded = _keep_columns(edges.u, edges.lit)
        if keep.sum() < 2:
            return None
        u, keep = _extend_to_border(edges.u, keep, runs, W_img)
        return self._ranged(inst, u, keep, runs, occluded, lines, edges, H_img, may_split)

    def _corner_corrected(self, unit: BandRanges, stock: StockCandidate, edges: _EdgeColumns, lines: BandLines):
        """Edge lines refitted to edge points moved out by the rounded corners' pull, and that pull's sigma.

        Rounded window corners pull the height edges inwards (much, near a
        window's side; a little everywhere where the windows are narrow in the
        image; ``estimator.corners``). Each edge point is moved back along
        the vertical by the predicted pull, then the lines are refitted (a
        point the model gets wrong stays an outlier). The sigma is relative
        (of the range): the blur's, the windows' phase's, the corner radius's
        (its tolerance) and the model's own share. Needs the stock's window width, pitch and corner
        radius; without them the lines are returned unchanged.
        """
        H = stock.window_height_m
        s_m = _along_band_m(unit, H) if stock.has_window_layout and len(unit.u) >= 3 else None
        if s_m is None:
            return lines, 0.0
        layout = WindowLayout(stock.window_width_m, stock.window_pitch_m, stock.window_corner_radius_m)
        m_per_px = np.abs(np.gradient(s_m, unit.u))
        px_per_m = (unit.v_bottom - unit.v_top) / H
        at = lambda cols, a: np.interp(cols, unit.u, a)
        cols = edges.u[(edges.u >= unit.u[0]) & (edges.u <= unit.u[-1])]
        if len(cols) < 3:
            return lines, 0.0
        phase = window_phase_m(at(cols, s_m), np.interp(cols, edges.u, edges.level), layout)

        def pull_m(c, blur, ph, lay=layout):  # predicted pull (metres) of edge points at columns c; 0 where none
            k = edge_cut_m(at(c, s_m), at(c, m_per_px), at(c, px_per_m), blur, lay, ph)
            return np.where(np.isfinite(k), k, 0.0)

        # both edges in one pass: the top edge's points move up, the bottom edge's down
        q_both = np.concatenate([edges.q_top, edges.q_bottom])
        n_top = len(edges.q_top)
        blur = edges.blur_px
        cut_m = pull_m(q_both[:, 0], blur, phase)
        dv = np.r_[-np.ones(n_top), np.ones(len(edges.q_bottom))] * cut_m * at(q_both[:, 0], px_per_m)
        moved = edges.ideal_px + dv[:, None] * edges.ideal_step_px  # in the ideal image, exact to ~1e-5 px
        along = at(q_both[:, 0], s_m)
        pos = np.mod(along - phase, layout.pitch_m) / layout.pitch_m  # each point's place within its window
        periodic = (np.ptp(along) >= PERIODIC_MIN_WINDOWS * layout.pitch_m
                    and layout.pitch_m <= PERIODIC_MAX_PITCH_PX * float(np.median(m_per_px)))
        refit = fit_band_lines(self.settings.calibration, moved[:n_top], moved[n_top:],
                               start=(lines.top.inliers, lines.bottom.inliers), undistorted=True,
                               window_phase=(pos[:n_top], pos[n_top:]) if periodic else None)
        if not refit:
            return lines, 0.0
        # the model's uncertainty: how far the mean pull of the kept points (at most 48 an edge) moves
        # when the blur is CORNER_BLUR_REL_SIGMA off or the windows CORNER_PHASE_SIGMA_PX columns
        idx = [np.flatnonzero(f.inliers)[np.unique(np.linspace(0, f.inliers.sum() - 1, 48).astype(int))] + off
               for f, off in ((refit.top, 0), (refit.bottom, n_top))]
        c = q_both[np.concatenate(idx), 0]
        nt = len(idx[0])
        base = cut_m[np.concatenate(idx)]
        dphase = CORNER_PHASE_SIGMA_PX * float(np.median(m_per_px))
        moved_pulls = pull_m(np.r_[c, c], np.r_[np.full(len(c), blur * (1 + CORNER_BLUR_REL_SIGMA)), np.full(len(c), blur)],
                             np.r_[np.full(len(c), phase), np.full(len(c), phase + dphase)])
        mean2 = lambda a: float(np.mean(a[:nt]) + np.mean(a[nt:]))  # top edge's mean + bottom edge's
        d_blur = mean2(moved_pulls[:len(c)]) - mean2(base)
        d_phase = mean2(moved_pulls[len(c):]) - mean2(base)
        # ... and when the corners' radius is off by its sigma (the stock's tolerance of it)
        rounder = WindowLayout(layout.width_m, layout.pitch_m, layout.corner_radius_m + stock.sigma_m("window_corner_radius"))
        d_radius = mean2(pull_m(c, blur, phase, rounder)) - mean2(base)
        # what the model itself may get wrong: a share of the pull most kept points have (where the
        # windows are narrow in the image, every column's; where they are wide, the few corner columns
        # the fits kept hardly move the lines)
        model = CORNER_MODEL_REL_SIGMA * float(np.median(base[:nt]) + np.median(base[nt:]))
        return refit, float(np.sqrt(d_blur**2 + d_phase**2 + d_radius**2 + model**2)) / H

    def _ranged(self, inst, u, keep, runs, occluded, lines, edges, H_img, may_split=False):
        s = self.settings
        cal = s.calibration
        us = u[keep].astype(np.float64)
        # ranges scale with the window height: measure the band at 1 m, then pick the stock
        unit = band_ranges(cal, lines, us, 1.0, with_sigma=False)
        if not unit:
            return None
        evidence = self._evidence(unit, u, runs, occluded, H_img)
        stock, confidence, scores = choose_stock(list(s.stocks), evidence)
        height = stock.window_height_m
        if inst.second_look:
            if not _at_window_height(cal, unit, stock, height, s.camera_height_above_rail_m):
                return None
            whole = whole_band_width_px(cal, unit, stock, height, s.camera_height_above_rail_m,
                                        s.limits.max_track_heading_rad)
            if whole is not None and whole > SECOND_LOOK_CAR_MAX_WIDTH_PX:
                return None
        if may_split:
            gap = self._car_gap(unit, stock, edges, height)
            if gap is not None:
                return _CarGap(gap, (lines.top.inliers, lines.bottom.inliers))
        lines, corner_rel_sigma = self._corner_corrected(unit, stock, edges, lines)
        unit = band_ranges(cal, lines, us, 1.0)
        if not unit:
            return None
        inside = (unit.v_top >= 0.0) & (unit.v_bottom <= H_img - 1.0)
        if inside.sum() < 2:
            return None
        rng = unit.range_m[inside] * height
        # the stock's own uncertainty: its window height scales every range of the band
        rel_sigma = np.hypot(unit.range_sigma_m[inside] / unit.range_m[inside], corner_rel_sigma)  # but the height's
        sig = rng * np.hypot(rel_sigma, stock.sigma_m("window_height") / height)
        p = unit.p_xz_m[inside] * height
        ut, vt, vb = unit.u[inside], unit.v_top[inside], unit.v_bottom[inside]
        side = LineFit(unit.side.point * height, unit.side.direction, unit.side.rms * height, unit.side.inliers)
        if s.range_model == "approx":
            h_px = vb - vt
            approx = range_approx_pinhole(height, cal.camera.fy, h_px)
            sig = sig / np.maximum(rng, 1e-9) * approx
            p = p / np.maximum(rng, 1e-9)[:, None] * approx[:, None]
            rng = approx
            side = side_line_of(p) or side
        # the outline covers the band where it is in view, also where one edge is off the image
        outline = (unit.u, np.clip(unit.v_top, -0.5, H_img - 0.5), np.clip(unit.v_bottom, -0.5, H_img - 0.5))
        det = self._detection(inst, ut, vt, vb, rng, sig, p, side, stock.stock_id, confidence, height, outline)
        width = evidence.window_width_per_m if evidence.window_width_per_m is not None else evidence.lone_run_width_per_m
        seen = windows_seen(len(runs), *(None if x is None else x * height for x in (width, evidence.window_pitch_per_m)),
                            evidence.windows,
                            None if evidence.length_per_m is None else evidence.length_per_m * height)
        det["windows"] = seen
        # which of its ends run out of view (the image's side border, or its top or bottom at that end): the
        # others are a window's outer edge, a car's end unless an occluder beside it hides more (tracking)
        w_img = cal.camera.image_size_px[0]
        det["out_of_view"] = [side for side, cut in (("left", ut[0] <= 1 or not inside[0]),
                                                     ("right", ut[-1] >= w_img - 2 or not inside[-1])) if cut]
        if len(s.stocks) > 1:
            det["stock_confidence"] = round(confidence, 3)
            if confidence < DECISION_CONFIDENCE:
                # each candidate's own range and sigma: its window height scales the range, its tolerance adds
                rel = float(np.median(rel_sigma))
                det["candidates"] = [
                    {"stock": c.stock_id, "range_m": round(float(np.median(rng) / height * c.window_height_m), 3),
                     "range_sigma_m": round(float(np.median(rng) / height * c.window_height_m
                                                  * np.hypot(rel, c.sigma_m("window_height") / c.window_height_m)), 3),
                     "score": round(sc, 3)} for c, sc in zip(s.stocks, scores)]
        return det

    def _evidence(self, unit: BandRanges, u, runs, occluded: bool, H_img: int) -> BandEvidence:
        """Window width, spacing and count in metres per metre of assumed window height."""
        if not runs:
            return BandEvidence(None, None, None)
        col_to_p = {int(c): p for c, p in zip(unit.u, unit.p_xz_m)}
        starts, widths = [], []
        for i, (a, b) in enumerate(runs):
            pa, pb = col_to_p.get(int(u[a])), col_to_p.get(int(u[b - 1]))
            if pa is None or pb is None:
                continue
            starts.append(pa)
            if 0 < i < len(runs) - 1 or len(runs) == 1:
                widths.append(float(np.hypot(*(pb - pa))))
        # from the second run on: the first may begin beyond the image border or behind an occluder
        pitches = [float(np.hypot(*(b - a))) for a, b in zip(starts[1:], starts[2:])]
        gaps = _gaps(runs)
        whole = (not occluded and u[runs[0][0]] > 1 and u[runs[-1][1] - 1] < self.settings.calibration.camera.image_size_px[0] - 2
                 and np.all(unit.v_top >= 0) and np.all(unit.v_bottom <= H_img - 1))
        separated = bool(gaps) and float(np.median(gaps)) >= 2
        return BandEvidence(float(np.median(widths)) if widths and separated else None,
                            float(np.median(pitches)) if len(pitches) >= 2 and separated else None,
                            len(runs) if whole and separated else None,
                            # one run, neither end cut by the border or an occluder (the plausibility checks')
                            widths[0] if len(runs) == 1 and widths and whole else None,
                            self._length(col_to_p, u, runs) if whole else None)

    @staticmethod
    def _length(col_to_p: dict, u, runs) -> float | None:
        """From the first run's first column to the last run's last, along the band (per metre of height)."""
        pa, pb = col_to_p.get(int(u[runs[0][0]])), col_to_p.get(int(u[runs[-1][1] - 1]))
        return None if pa is None or pb is None else float(np.hypot(*(pb - pa)))

    def _seed(self, inst, u, top, bottom, seen_deg, slope, H_img):
        """The seed paper's method: mask-contour edges, distorted-image lines, Hough vertical, D = H f / h."""
        s = self.settings
        cal = s.calibration
        ft = fit_line_tls(np.stack([u, top - 0.5], -1))
        fb = fit_line_tls(np.stack([u, bottom + 0.5], -1))
        if not ft or not fb:
            return None
        t = np.tan(np.radians(seen_deg)) if seen_deg is not None else 0.0  # du/dv of the verticals seen

        def row(fit, uu):
            d, p = fit.direction, fit.point
            return p[1] + (uu - p[0]) * d[1] / d[0]

        us = u.astype(np.float64)
        vt = row(ft, us)
        # walk from the upper line along the vertical direction to the lower line
        slope_b = fb.direction[1] / fb.direction[0]
        dv = (row(fb, us) - vt) / (1.0 - slope_b * t)
        h_px = dv * np.sqrt(1.0 + t * t)
        vb = vt + dv
        stock = s.stocks[0]
        height = stock.window_height_m
        rng = range_approx_pinhole(height, cal.camera.fy, h_px)
        ok = np.isfinite(rng) & (vt >= 0) & (vb <= H_img - 1)
        if ok.sum() < 2:
            return None
        v = rays_level(cal.camera, np.stack([us[ok], (vt[ok] + vb[ok]) / 2], -1), cal.pitch_rad, cal.roll_rad)
        az = v[:, [0, 2]] / np.linalg.norm(v[:, [0, 2]], axis=1, keepdims=True)
        p = az * rng[ok, None]
        side = side_line_of(p)
        sig = np.full(int(ok.sum()), np.nan)
        return self._detection(inst, us[ok], vt[ok], vb[ok], rng[ok], sig, p, side if side else None,
                               stock.stock_id, 1.0, height)

    @staticmethod
    def _detection(inst, u, vt, vb, rng, sig, p, side, stock_id, confidence, height, outline=None):
        ou, ot, ob = outline if outline is not None else (u, vt, vb)
        n = len(ou)
        step = max(1, n // 24)
        idx = np.r_[np.arange(0, n, step), n - 1]
        polygon = np.concatenate([np.stack([ou[idx], ot[idx]], -1), np.stack([ou[idx], ob[idx]], -1)[::-1]])
        if side:
            nearest = side.point - (side.point @ side.direction) * side.direction
            dz = side.direction if side.direction[1] >= 0 else -side.direction
            side_line = {"x_m": round(float(nearest[0]), 4), "z_m": round(float(nearest[1]), 4),
                         "heading_deg": round(float(np.degrees(np.arctan2(dz[0], dz[1]))), 3)}
        else:
            side_line = None
        good = np.isfinite(sig)
        cols = {"u": np.round(u, 2), "v_top": np.round(vt, 3), "v_bottom": np.round(vb, 3), "range_m": np.round(rng, 4),
                "range_sigma_m": np.round(sig, 4), "x_m": np.round(p[:, 0], 4), "z_m": np.round(p[:, 1], 4)}
        if not good.all():  # no sigma (the seed's method): leave the key out rather than write null
            del cols["range_sigma_m"]
        names, values = list(cols), [c.tolist() for c in cols.values()]
        samples = [dict(zip(names, row)) for row in zip(*values)]
        det = {"id": 0, "score": round(float(inst.score), 3),
               "polygon": [[round(float(a), 1), round(float(b), 1)] for a, b in polygon],
               "stock": stock_id, "window_height_m": height,
               "range_m": round(float(np.median(rng)), 4),
               "range_sigma_m": round(float(np.median(sig[good])), 4) if good.any() else None,
               "side_line": side_line, "samples": samples}
        if det["range_sigma_m"] is None:
            del det["range_sigma_m"]
        if det["side_line"] is None:
            del det["side_line"]
        return det
