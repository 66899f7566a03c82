"""Carriages tracked across frames along the line's tracks (pure: numpy and scipy; issue 18, item 3).

Stage: ranges -> **tracks**. Each ranged band (one car) becomes an ``Observation`` in the
line's ground frame: which of the line's tracks it lies beside, the chainage of its centre
along that track with a sigma, and its side's lateral offset (``observe``). A ``Tracker``
keeps one causal Kalman filter per carriage (no look-ahead: each frame's estimate uses that
frame and the ones before it only):

- state ``[s, v]``: the car's centre's chainage on its track and its speed along it
  (positive towards increasing chainage), a constant-velocity model driven by white
  acceleration of ``accel_std_mps2`` (process noise ``q = a^2 [[dt^4/4, dt^3/2], [dt^3/2,
  dt^2]]``); the lateral offset of its side is a constant, averaged with its sigma;
- association: each frame, observations are matched to predicted tracks by the Hungarian
  method on their Mahalanobis distance, gated at ``gate_sigmas``, each track on its own line
  track (an observation that may be on several, where tracks merge at a switch, offers its
  chainage on each); what matches nothing starts a tentative track on its most probable one;
- a track is confirmed after ``confirm_hits`` hits within ``confirm_frames`` frames by bands that
  place a car (``Observation.anchored``: a part of one seen anywhere along it confirms nothing; until
  then its evidence may make a zone unknown, never clear), survives frames unseen (a
  pillar, a glare frame) with its id, and ends ``max_unseen_s`` after it was last seen;
- its stock is decided over its whole life: each observation's candidate scores add to the
  track's log-likelihoods (``stock_scores``), so that a far car ranged once as the other
  stock at confidence 0.5 does not switch a car seen as one stock at confidence 1.0.

The camera train stands still here (``--at``); its motion (odometry) is removed before
observations are formed once it moves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import linear_sum_assignment

from estimator.plausibility import ANY_BODY_HALF_WIDTH_M, BODY_SWAY_M, CAR_LENGTH_TOL, TrackSides, ground_rays_of, track_feet

__all__ = ["ANY_BODY", "Observation", "TrackerSettings", "CarTrack", "Tracker", "observe", "observe_all", "occluded_ends", "on_one_side_line", "predicted", "run_on", "snapshot", "track_range"]

LOG_FLOOR = 1e-3  # a candidate score's floor in the stock log-likelihood (one frame cannot veto a stock)
END_SIGMA_M = 0.15  # a whole band's centre from its two ends (a window's corner, a column each), one sigma
WHOLE_SHARE = 0.9  # a band is a whole car's when it spans this share of the stock's band at least
SEEN_END_SIGMA_M = 1.0  # a band's end in view as its car's end, one sigma (a pillar beside it may hide a window)
TRAIN_LATERAL_M = 0.5  # cars whose sides lie this near one side line, on one line track, ...
TRAIN_SPAN_M = 120.0  # ... and this near each other, are taken for cars of one train (they share its speed)


def on_one_side_line(line_a: str, lateral_a_m: float, line_b: str, lateral_b_m: float) -> bool:
    """Whether two cars' sides lie on one side line: on one line track, within ``TRAIN_LATERAL_M`` across it
    (cars of one train, or one car seen twice)."""
    return line_a == line_b and abs(lateral_a_m - lateral_b_m) <= TRAIN_LATERAL_M
OCCLUDER_END_RAD = 0.004  # a fixed occluder this near a band's end in the view borders it (a mask's edge: a few px)
MIN_ON_TRACK = 0.5  # a band may be on a track when this share of its feet lie inside the track's ends
# a body of unknown stock: its half width (the middle of the plausible ones) and that half width's sigma (uniform)
ANY_BODY = (float(np.mean(ANY_BODY_HALF_WIDTH_M)), float(np.ptp(ANY_BODY_HALF_WIDTH_M) / np.sqrt(12.0)))


@dataclass(frozen=True)
class Observation:
    """One ranged band in the ground frame, beside one of the line's tracks."""

    det_id: int
    track_id: str  # the line's track it lies beside
    s_m: float  # chainage of the band's centre along that track
    s_sigma_m: float
    lateral_m: float  # the side's offset from the track's centre line (positive left)
    lateral_sigma_m: float
    whole: bool  # both ends of the band seen: its centre is the car's
    stock_scores: tuple[tuple[str, float], ...] = ()
    track_probabilities: tuple[tuple[str, float], ...] = ()  # (line track, probability) of every track it may be on
    chainages: tuple[tuple[str, float], ...] = ()  # (line track, its centre's chainage there) of the same tracks
    anchored: bool = True  # its centre placed on a car's (a whole band, or one end seen), not anywhere along one
    # the part of ``s_sigma_m`` shared with the next frames' observations of the same car (its range's scale along
    # the track, the yaw's, the camera's place: a far band's height is misread alike frame after frame), which no
    # filtering averages away
    s_shared_sigma_m: float = 0.0

    def chainage_on(self, line_track: str) -> float | None:
        """The centre's chainage on ``line_track`` when it may be on it (``s_m`` on its own), else None."""
        if line_track == self.track_id:
            return self.s_m
        return dict(self.chainages).get(line_track)


def _medians(a: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Each row's median over its masked-in values (``a``: ``(..., N)``; ``mask`` broadcast to it, every row with
    one value at least): one sort for all of them (``observe_all`` takes a dozen a band on each track)."""
    a = np.sort(np.where(mask, a, np.inf), axis=-1)
    n = np.broadcast_to(mask.sum(axis=-1), a.shape[:-1]).ravel()
    flat = a.reshape(-1, a.shape[-1])
    rows = np.arange(len(flat))
    return ((flat[rows, (n - 1) // 2] + flat[rows, n // 2]) / 2).reshape(a.shape[:-1])


def observe(det: dict, sides: TrackSides, band_length_m: float | None = None, body_half_width_m: float = ANY_BODY[0],
            body_half_width_sigma_m: float = ANY_BODY[1]) -> Observation | None:
    """One detection as an observation (``observe_all``'s, for one band): ``band_length_m`` its stock's band
    length (None: unknown), ``body_half_width_m`` with its sigma where its side lies from a track's centre."""
    return observe_all([det], sides, [(band_length_m, body_half_width_m, body_half_width_sigma_m)])[0]


def observe_all(dets: list[dict], sides: TrackSides, bodies: list[tuple]) -> list[Observation | None]:
    """A frame's detections as observations, each on the most probable of the line's tracks, or None when most of
    its feet lie beyond every track's ends (a band straddling a track's end is on it when half its feet are).
    ``bodies``: each detection's ``(band_length_m, body_half_width_m, body_half_width_sigma_m)`` (``observe``'s
    defaults where its stock is unknown). All bands are taken at once, padded to the longest (a frame's cost is
    a few dozen array operations, not a few hundred a band).

    Which track: on each track whose extent holds the band, the samples' median miss of where a body's
    side lies (``body_half_width_m`` from the centre line, all along it: a side parallel to T2, seen where
    a crossover leaves it, keeps T2's offset and misses the crossover's) against its sigma (the range's
    sigma across that track, the camera's lateral sigma, the body's half width's, a body's sway): a
    Gaussian likelihood, normalized over the tracks (``track_probabilities``).

    The centre's chainage: the midpoint of the samples' feet, to ``END_SIGMA_M`` besides the ranges' sigma, a
    quarter of the end columns' metres (``_column_m``) and, for a whole band, its length's miss of the stock's
    band as a uniform shift. Whole: both ends seen and its length (``windows.length_m``, or its feet's span where
    that is not measured) within ``WHOLE_SHARE`` to 1 + ``CAR_LENGTH_TOL`` of the stock's ``band_length_m``
    and a column at each end; with no band length known, as the pipeline measured it (and every band places a
    car: a part cannot be told from one). A band not seen whole with one end cut (out of the image, ``out_of_view``, or at the edge of
    one of the line's fixed occluders, ``occluded_ends``) has its centre half a band from the
    end in view, to ``SEEN_END_SIGMA_M`` more (a car leaving the view keeps its speed: the visible part's
    midpoint would stand still at the border and drag the track's speed to half or none); one cut at both
    ends or hidden by an occluder has its visible part's midpoint, its sigma then holding the half of a car's
    band the hidden part may be; it places no car (``anchored`` false: it confirms no track).
    """
    if not dets:
        return []
    if not all(det.get("samples") for det in dets):  # a band with no samples is no observation
        ranged = [i for i, det in enumerate(dets) if det.get("samples")]
        found = dict(zip(ranged, observe_all([dets[i] for i in ranged], sides, [bodies[i] for i in ranged])))
        return [found.get(i) for i in range(len(dets))]
    gx, gy, ray, r, rs, u, valid = ground_rays_of(dets, sides)
    half, half_sigma = (np.array([b[k] for b in bodies], np.float64) for k in (1, 2))
    found = [(track_id, track_feet(path, sides.camera, gx, gy, half[:, None], half[:, None]))
             for track_id, path in sides.tracks]
    found = [(track_id, feet) for track_id, feet in found if feet is not None]
    out: list[Observation | None] = [None] * len(dets)
    if not found:
        return out
    names = [track_id for track_id, _ in found]
    # every track's feet at once: (tracks, bands, samples)
    S, LAT, H, MISS = (np.stack([getattr(f, k) for _, f in found]) for k in ("chainage_m", "lateral_m", "heading_rad",
                                                                            "miss_m"))
    ON = np.stack([f.on for _, f in found]) & valid
    held = ON.sum(axis=-1) >= MIN_ON_TRACK * valid.sum(axis=-1)  # (tracks, bands; a band has a sample at least)
    sin_h, cos_h = np.sin(H), np.cos(H)
    ACROSS = np.abs(ray[..., 0] * -sin_h + ray[..., 1] * cos_h)
    along = np.sqrt(np.maximum(1.0 - ACROSS**2, 0.0))
    # the range's sigma moves a point along its ray, the yaw's across it; the body's half width and sway
    miss, range_across, yaw_along = _medians(np.stack([MISS, rs * ACROSS, sides.yaw_std_rad * r * along]),
                                             ON | ~held[..., None])
    sigma = np.sqrt(range_across**2 + yaw_along**2 + sides.lateral_std_m**2 + half_sigma**2 + BODY_SWAY_M**2)
    ll = np.where(held, -0.5 * (miss / sigma) ** 2, -np.inf)  # (tracks, bands)
    lo_all, hi_all = np.where(ON, S, np.inf).min(axis=-1), np.where(ON, S, -np.inf).max(axis=-1)
    best = (np.argmax(ll, axis=0), np.arange(len(dets)))  # each band's most probable track
    on, across, s, lat = ON[best], ACROSS[best], S[best], LAT[best]
    on = on | ~np.isfinite(ll.max(axis=0))[:, None]  # (a band on no track: a row of values, left out below)
    along_t = np.abs(ray[..., 0] * cos_h[best] + ray[..., 1] * sin_h[best])
    # the samples share their edge lines: their range errors move together (a scale along the rays)
    s_range, s_yaw, l_range, l_yaw, lateral = _medians(
        np.stack([rs * along_t, r * across, rs * across, sides.yaw_std_rad * r * along_t, lat]), on)
    lo, hi = lo_all[best], hi_all[best]
    # the ends of each band's samples on its track (column order): an end beside a fixed occluder is not its car's
    first, last = np.argmax(on, axis=1), on.shape[1] - 1 - np.argmax(on[:, ::-1], axis=1)
    rows = np.arange(len(dets))
    # metres along the track a column spans at each end (far off and at a grazing angle, a column is metres):
    # an end is placed to half a column, a band's length to a column at each end
    column_m = [_column_m(s, u, on, rows, end, inner) for end, inner in
                ((first, np.minimum(first + 1, on.shape[1] - 1)), (last, np.maximum(last - 1, 0)))]
    ends_m = column_m[0] + column_m[1]
    # shared from frame to frame: the range's scale and the yaw's along the track, and the camera's own place
    s_shared = np.sqrt(s_range**2 + (sides.yaw_std_rad * s_yaw) ** 2 + sides.along_std_m**2)
    s_sigma = np.sqrt(s_shared**2 + END_SIGMA_M**2 + (np.hypot(*column_m) / 4) ** 2)  # and each frame's own
    lat_sigma = np.sqrt(l_range**2 + sides.lateral_std_m**2 + l_yaw**2)
    hidden = _occluded_ends_of(np.stack([ray[rows, first], ray[rows, last]], 1), np.stack([r[rows, first], r[rows, last]], 1),
                               sides)
    hidden = [h if n >= 2 else [] for h, n in zip(hidden, on.sum(axis=1))]
    for i, det in enumerate(dets):
        k = np.flatnonzero(held[:, i])  # the tracks that may hold it
        if not len(k):
            continue
        p = np.exp(ll[k, i] - ll[k, i].max())
        p /= p.sum()
        probabilities = tuple((names[j], round(float(q), 4)) for j, q in zip(k, p))
        chainages = tuple((names[j], float((lo_all[j, i] + hi_all[j, i]) / 2)) for j in k)
        band_length_m = bodies[i][0]
        # a band seen whole (both ends, neither cut by the frame nor hidden), as long as a car's: its centre is
        # the car's, to about its ends' placing; else its visible part's centre, half a car's band off at worst
        cut = sorted(set(det.get("out_of_view") or ()) | set(hidden[i]))
        length = (det.get("windows") or {}).get("length_m")
        if length is None and not cut and band_length_m:  # both ends seen, its windows' length not measured (a
            length = float(hi[i] - lo[i])  # fixed occluder hid its middle, its windows ran together): its feet's span
        # (one car's: not shorter than WHOLE_SHARE of its band, not longer than CAR_LENGTH_TOL more: two cars'
        # bands run together far away, their gap under a pixel, are no car's, and their midpoint is a gap's)
        one_car = length is not None and (band_length_m is None or WHOLE_SHARE * band_length_m - ends_m[i] <= length
                                          <= (1.0 + CAR_LENGTH_TOL) * band_length_m + ends_m[i])
        whole = not cut and one_car
        centre, centre_sigma, anchored = float((lo[i] + hi[i]) / 2), float(s_sigma[i]), True
        if whole and band_length_m:  # shorter or longer than the car's band: the miss lies at one end or the other
            # or split between them, which unknown: the centre anywhere within half of it (uniform)
            centre_sigma = float(np.hypot(centre_sigma, abs(length - band_length_m) / (2 * np.sqrt(3.0))))
        if not whole and band_length_m:
            seen_end = _seen_end(s[i][on[i]], cut, band_length_m)
            if seen_end is None:  # both ends cut, or neither by the frame (an occluder): anywhere along the car
                centre_sigma, anchored = float(np.hypot(centre_sigma, band_length_m / 2)), False
            else:  # one end out of view: the car's centre is half its band from the end that is seen
                centre, centre_sigma = seen_end, float(np.hypot(centre_sigma, SEEN_END_SIGMA_M))
        stock = tuple((c["stock"], float(c["score"])) for c in det.get("candidates", ()))
        if not stock and det.get("stock"):
            stock = ((det["stock"], 1.0),)
        out[i] = Observation(int(det.get("id", 0)), names[int(best[0][i])], centre, centre_sigma,
                             float(lateral[i]), float(lat_sigma[i]), bool(whole), stock, probabilities, chainages,
                             anchored, float(s_shared[i]))
    return out


def _column_m(s: np.ndarray, u: np.ndarray, on: np.ndarray, rows: np.ndarray, end: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """Each band's metres of chainage per image column at one end: between its sample ``end`` and the one
    inside it (``inner``), both on its track; 0 where not measurable (one sample, or no columns given)."""
    du = np.abs(u[rows, inner] - u[rows, end])
    ok = on[rows, inner] & (du > 0)  # (NaN columns compare false)
    return np.where(ok, np.abs(s[rows, inner] - s[rows, end]) / np.where(ok, du, 1.0), 0.0)


def occluded_ends(ray: np.ndarray, r: np.ndarray, sides: TrackSides) -> list[str]:
    """The band's ends ("left": its first sample's, "right": its last's) that a fixed occluder nearer than them
    borders in the camera's view (within ``OCCLUDER_END_RAD``): such an end is the occluder's edge, not a car's.

    ``ray``, ``r``: the samples' unit rays from the camera in the ground frame and their distances, in column
    order (``plausibility.ground_rays``); a band of one sample has no ends to judge.
    """
    if len(r) < 2:
        return []
    return _occluded_ends_of(np.stack([ray[0], ray[-1]])[None], np.array([[r[0], r[-1]]]), sides)[0]


def _occluded_ends_of(end_rays: np.ndarray, end_r: np.ndarray, sides: TrackSides) -> list[list[str]]:
    """``occluded_ends`` of several bands at once from their ends' unit rays ``(bands, 2, 2)`` (left end, right
    end) and distances ``(bands, 2)``: every occluder's corners' bearings against every end's ray in one go."""
    if not sides.occluders:
        return [[] for _ in end_r]
    cam = np.array([sides.camera.x_m, sides.camera.y_m])
    ahead = np.array([np.cos(sides.camera.heading_rad), np.sin(sides.camera.heading_rad)])
    corners = max(len(f) for f in sides.occluders)
    # the footprints from the camera, each padded with its first corner: (occluders, corners, 2)
    w = np.stack([np.concatenate([f, np.repeat(f[:1], corners - len(f), axis=0)]) for f in
                  (np.asarray(f, np.float64) for f in sides.occluders)]) - cam
    in_front = np.all(w @ ahead > 0.0, axis=1)  # one behind the camera (in part) hides nothing of a band
    nearest = np.hypot(w[..., 0], w[..., 1]).min(axis=1)
    d = end_rays[:, :, None, None, :]  # (bands, ends, 1, 1, 2) against (occluders, corners, 2)
    theta = np.arctan2(d[..., 0] * w[..., 1] - d[..., 1] * w[..., 0], np.sum(w * d, axis=-1))
    # an occluder borders an end when its bearings come within the margin of the end's ray, on either side
    # (past the end it hides more of the car; inside the band, the end itself); one beyond the end hides nothing
    borders = (theta.max(axis=-1) >= -OCCLUDER_END_RAD) & (theta.min(axis=-1) <= OCCLUDER_END_RAD)
    hidden = np.any(borders & in_front & (nearest < end_r[..., None]), axis=-1)  # (bands, ends)
    return [[name for name, h in zip(("left", "right"), row) if h] for row in hidden.tolist()]


def _seen_end(s: np.ndarray, cut_ends, band_length_m: float) -> float | None:
    """The car's centre from the one end of its band that is seen, or None (both ends cut, neither, or a
    visible part longer than a car's band: not one car's end).

    ``s``: the samples' chainages in column order; ``cut_ends``: the band's ends ("left", "right") that run out
    of the image or meet a fixed occluder. The band's other end is its first or last window's outer edge; the
    centre lies half the stock's band length from it, towards the end that is cut.
    """
    if len(cut_ends) != 1:
        return None
    seen, cut = (float(s[-1]), float(s[0])) if cut_ends[0] == "left" else (float(s[0]), float(s[-1]))
    if abs(cut - seen) > band_length_m * (1.0 + CAR_LENGTH_TOL):
        return None
    return seen + float(np.sign(cut - seen)) * band_length_m / 2


def _normalized(loglik: dict) -> dict:
    """Summed log-likelihoods as probabilities (to 4 decimals)."""
    if not loglik:
        return {}
    top = max(loglik.values())
    p = {k: math.exp(v - top) for k, v in loglik.items()}  # (a few tracks or stocks: plain floats are faster)
    total = sum(p.values())
    return {k: round(v / total, 4) for k, v in p.items()}


@dataclass(frozen=True)
class TrackerSettings:
    """How tracks start, are confirmed and end; the process noise (docs/estimator.md, "Tracks")."""

    accel_std_mps2: float = 1.0  # white acceleration along the track, one sigma: a metro train's service braking
    initial_speed_std_mps: float = 15.0  # a new track's speed, one sigma (unknown: up to ~25 m/s in a turnout area)
    gate_sigmas: float = 4.0  # Mahalanobis distance of an observation to a track's prediction, at most
    confirm_hits: int = 3
    confirm_frames: int = 5
    max_unseen_s: float = 2.0
    merge_m: float = 3.0  # two tracks this near on one line track ... (cars of a train are a car's length apart)
    merge_speed_mps: float = 3.0  # ... moving this alike are one car's
    train_speed_std_mps: float = 0.2  # a car's speed less its train's (couplers: they move together), one sigma


@dataclass
class CarTrack:
    """One carriage's track: its state along a line track, and what it has been seen as."""

    track_id: int
    line_track: str
    x: np.ndarray  # [s_m, v_mps]
    P: np.ndarray  # its covariance (2x2)
    lateral_m: float
    lateral_var: float
    last_seen_s: float
    hits: list = field(default_factory=list)  # frames it was seen in (their numbers)
    placed: list = field(default_factory=list)  # those of them whose band placed a car (``Observation.anchored``)
    confirmed: bool = False
    stock_loglik: dict = field(default_factory=dict)
    stock_observations: int = 0  # observations that scored stocks
    detection: int | None = None  # the frame's detection it was seen as (its ``id``), None when unseen
    line_track_loglik: dict = field(default_factory=dict)  # each line track's summed log-probability
    train_id: int | None = None  # the train it is a car of this frame (``estimator.trains``), None: none known
    shared_var: float = 0.0  # its chainage's shared error (variance): its observations' shared sigmas as its gain
    # weighed them (an error the same in every frame is not averaged down: each correction moves it by its gain),
    # never under its latest observation's

    @property
    def stock(self) -> str | None:
        """The stock decided over the track's life (the greatest summed log-likelihood)."""
        return max(self.stock_loglik, key=self.stock_loglik.get) if self.stock_loglik else None

    def stock_scores(self) -> dict:
        """The stocks' probabilities over the track's life (normalized likelihoods)."""
        return _normalized(self.stock_loglik)

    def line_track_probabilities(self) -> dict:
        """Which of the line's tracks it is on, over its life: each observation's probabilities multiplied
        (a track an observation did not hold scores ``LOG_FLOOR`` there), normalized."""
        return _normalized(self.line_track_loglik)

    def chainage_var(self) -> float:
        """The variance of its chainage: the filter's, but never under its shared part (``shared_var``: the filter
        takes each frame's error as new; the part a band's range scale makes is the same frame after frame, and
        no number of frames averages it away)."""
        return max(float(self.P[0, 0]), self.shared_var)

    def state(self) -> dict:
        """The JSON-ready state (``tracks`` of a frame record)."""
        return {"id": self.track_id, "line_track": self.line_track, "confirmed": self.confirmed, "detection": self.detection,
                "chainage_m": round(float(self.x[0]), 3), "chainage_sigma_m": round(math.sqrt(self.chainage_var()), 3),
                "speed_mps": round(float(self.x[1]), 3), "speed_sigma_mps": round(float(np.sqrt(self.P[1, 1])), 3),
                "lateral_m": round(self.lateral_m, 3), "lateral_sigma_m": round(float(np.sqrt(self.lateral_var)), 3),
                "last_seen_s": round(self.last_seen_s, 3), "stock": self.stock, "stock_scores": self.stock_scores(),
                "line_track_probabilities": self.line_track_probabilities(), "train": self.train_id}


def _motion(dt: float, accel_std_mps2: float) -> tuple[np.ndarray, np.ndarray]:
    """The constant-velocity model's transition and process noise over ``dt`` seconds."""
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = accel_std_mps2**2 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    return F, Q


def predicted(track: CarTrack, dt: float, accel_std_mps2: float = TrackerSettings.accel_std_mps2) -> CarTrack:
    """A copy of ``track`` carried ``dt`` seconds on by its motion model (where a track no longer seen may be)."""
    F, Q = _motion(dt, accel_std_mps2)
    return replace(track, x=F @ track.x, P=F @ track.P @ F.T + Q, hits=list(track.hits), placed=list(track.placed),
                   stock_loglik=dict(track.stock_loglik), line_track_loglik=dict(track.line_track_loglik))


def snapshot(track: CarTrack) -> CarTrack:
    """A copy of ``track`` as it is now (``predicted`` over no time, without its arithmetic)."""
    return replace(track, x=track.x.copy(), P=track.P.copy(), hits=list(track.hits), placed=list(track.placed),
                   stock_loglik=dict(track.stock_loglik), line_track_loglik=dict(track.line_track_loglik))


def track_range(track: CarTrack, sides: TrackSides) -> tuple[float, float]:
    """The car's range (the horizontal distance from the optical centre to its side at its centre's chainage, its
    side ``lateral_m`` off its line track's centre line) and that range's sigma from the track's chainage and
    lateral variances (the range's gradient along the track and across it)."""
    x, y, h = (float(v) for v in dict(sides.tracks)[track.line_track].pose(float(track.x[0])))
    t, n = np.array([np.cos(h), np.sin(h)]), np.array([-np.sin(h), np.cos(h)])
    d = np.array([x, y]) + track.lateral_m * n - np.array([sides.camera.x_m, sides.camera.y_m])
    r = float(np.hypot(*d))
    u = d / r
    return r, float(np.sqrt(float(u @ t) ** 2 * track.chainage_var() + float(u @ n) ** 2 * track.lateral_var))


def run_on(t: CarTrack, joins) -> bool:
    """Move a track whose car has run off its line track's end where that track joins another (a crossover's
    branch at its switch, ``joins``: the line's ``Join``s) onto the other: its chainage and speed carried
    over (``Join.carry``: the map's factor is +-1, so the covariance is unchanged), its side's offset turned
    with the other's direction of chainage, and the life's evidence that it is on the track it left becomes
    evidence for the one it is on (that one ends there). Whether it moved."""
    for j in joins:
        carried = j.carry(float(t.x[0]), float(t.x[1])) if j.track_id == t.line_track else None
        if carried is None:
            continue
        t.x = np.array(carried)
        if j.direction * j.beyond < 0:  # chainage now runs the other way: left of it is the other side
            t.lateral_m = -t.lateral_m
        ll = t.line_track_loglik
        floor = len(t.hits) * float(np.log(LOG_FLOOR))
        ll[j.track_id], ll[j.onto] = ll.get(j.onto, floor), ll.get(j.track_id, floor)
        t.line_track = j.onto
        return True
    return False


class Tracker:
    """Causal tracking of carriages along the line's tracks (see the module docstring)."""

    def __init__(self, settings: TrackerSettings | None = None, joins: tuple = ()) -> None:
        self.settings = settings or TrackerSettings()
        self.joins = joins  # the line's ``Join``s (``TrackSides.joins``): cars run off a branch's end onto its track
        self.tracks: list[CarTrack] = []
        self._next_id = 0
        self._time: float | None = None
        self._frame = -1

    def _predict(self, dt: float) -> None:
        """Every track carried ``dt`` on (``_motion``'s model, written out: a 2x2 in numpy costs more than its sums)."""
        q = self.settings.accel_std_mps2**2
        q00, q01, q11 = q * dt**4 / 4, q * dt**3 / 2, q * dt**2
        for tr in self.tracks:
            (s, v), ((p00, p01), (_, p11)) = tr.x.tolist(), tr.P.tolist()
            tr.x = np.array([s + dt * v, v])
            c01 = p01 + dt * p11
            tr.P = np.array([[p00 + dt * p01 + dt * c01 + q00, c01 + q01], [c01 + q01, p11 + q11]])

    def _run_on(self) -> None:
        """Each track whose car has run off a branch's end goes on along the track it joins (``run_on``)."""
        for t in self.tracks:
            run_on(t, self.joins)

    def update(self, time_s: float, observations: list[Observation]) -> list[CarTrack]:
        """Advance to ``time_s`` (seconds, non-decreasing), take this frame's observations; the live tracks."""
        if self._time is not None and time_s < self._time:
            raise ValueError(f"time runs backwards: {time_s} s after {self._time} s")
        self._frame += 1
        if self._time is not None:
            self._predict(time_s - self._time)
            self._run_on()
        self._time = time_s
        for t in self.tracks:
            t.detection = None
        unmatched = list(range(len(observations)))
        if observations and self.tracks:
            # a track meets an observation on its own line track: where two tracks merge at a switch, an
            # observation that may be on either is matched on the one the track is on (its id goes on)
            cost = np.full((len(self.tracks), len(observations)), np.inf)
            for a, t in enumerate(self.tracks):
                for b, o in enumerate(observations):
                    s_obs = o.chainage_on(t.line_track)
                    if s_obs is not None:
                        cost[a, b] = (s_obs - t.x[0]) ** 2 / (t.P[0, 0] + o.s_sigma_m**2)
            gate = self.settings.gate_sigmas**2
            rows, cols = linear_sum_assignment(np.where(np.isfinite(cost) & (cost <= gate), cost, 1e9))
            for a, b in zip(rows, cols):
                if cost[a, b] <= gate:
                    self._correct(self.tracks[a], observations[b], time_s)
                    unmatched.remove(b)
        for i in unmatched:  # (one that places no car starts a track it cannot confirm: its zones stay unknown)
            self._start(observations[i], time_s)
        self._move_with_trains()
        s = self.settings
        for t in self.tracks:
            recent = [f for f in t.placed if f > self._frame - s.confirm_frames]  # (a part of a car seen anywhere
            # along it matches a track within metres: it confirms nothing)
            t.confirmed = t.confirmed or len(recent) >= s.confirm_hits
        self.tracks = [t for t in self.tracks if time_s - t.last_seen_s <= s.max_unseen_s]
        self._merge_duplicates()
        return self.tracks

    def mates(self, t: CarTrack) -> list[CarTrack]:
        """The confirmed tracks seen this frame that run beside ``t`` as cars of one train: on its line track,
        their sides on its side line (within ``TRAIN_LATERAL_M``), within ``TRAIN_SPAN_M`` of it."""
        return [k for k in self.tracks if k is not t and k.confirmed and k.detection is not None
                and on_one_side_line(k.line_track, k.lateral_m, t.line_track, t.lateral_m)
                and abs(k.x[0] - t.x[0]) <= TRAIN_SPAN_M]

    def _move_with_trains(self) -> None:
        """A car not seen this frame, or first seen in it, moves with its train: its speed is corrected by the
        median speed of the cars seen beside it (``mates``), to its sigma and ``train_speed_std_mps`` (a car
        hidden behind a pillar, or one whose band far away does not move in the image, keeps its train's pace
        rather than standing where it was last seen; a car entering the view starts at its train's speed)."""
        H = np.array([0.0, 1.0])
        for t in self.tracks:
            if t.detection is not None and len(t.hits) > 1:
                continue
            mates = self.mates(t)
            if not mates:
                continue
            v = float(np.median([k.x[1] for k in mates]))
            var = float(np.median([k.P[1, 1] for k in mates])) + self.settings.train_speed_std_mps**2
            K = t.P @ H / (float(H @ t.P @ H) + var)
            t.x = t.x + K * (v - t.x[1])
            t.P = (np.eye(2) - np.outer(K, H)) @ t.P

    def _merge_duplicates(self) -> None:
        """Two tracks that have become one car's (on one line track, their chainages within ``merge_m`` and
        their speeds within ``merge_speed_mps``: a car whose observation once missed its track's gate started a
        second one) go on as one: the older id, with the state of the one seen last (and its evidence added)."""
        s = self.settings
        keep: list[CarTrack] = []
        for t in sorted(self.tracks, key=lambda t: t.track_id):
            twin = next((k for k in keep if k.line_track == t.line_track and abs(k.x[0] - t.x[0]) <= s.merge_m
                         and abs(k.x[1] - t.x[1]) <= s.merge_speed_mps), None)
            if twin is None:
                keep.append(t)
                continue
            if t.last_seen_s > twin.last_seen_s or (t.last_seen_s == twin.last_seen_s and t.P[0, 0] < twin.P[0, 0]):
                twin.x, twin.P, twin.last_seen_s, twin.detection = t.x, t.P, t.last_seen_s, t.detection
                twin.lateral_m, twin.lateral_var = t.lateral_m, t.lateral_var
                twin.shared_var = t.shared_var
            twin.hits = sorted(set(twin.hits) | set(t.hits))
            twin.placed = sorted(set(twin.placed) | set(t.placed))
            twin.confirmed = twin.confirmed or t.confirmed
        self.tracks = keep

    def _correct(self, t: CarTrack, o: Observation, time_s: float) -> None:
        H = np.array([1.0, 0.0])
        S = float(H @ t.P @ H) + o.s_sigma_m**2
        K = t.P @ H / S
        t.x = t.x + K * (o.chainage_on(t.line_track) - t.x[0])
        t.P = (np.eye(2) - np.outer(K, H)) @ t.P
        w = 1.0 / o.lateral_sigma_m**2
        t.lateral_m = (t.lateral_m / t.lateral_var + o.lateral_m * w) / (1.0 / t.lateral_var + w)
        t.lateral_var = 1.0 / (1.0 / t.lateral_var + w)
        t.last_seen_s = time_s
        # the shared error moves with the estimate: the gain-weighted mix of the old and the observation's (a
        # fully correlated sum of sigmas, not of variances), and not under the observation's own (the range
        # scale's error where the car is now: it grows as a car runs away)
        mixed = (1.0 - float(K[0])) * math.sqrt(t.shared_var) + float(K[0]) * o.s_shared_sigma_m
        t.shared_var = max(mixed, o.s_shared_sigma_m) ** 2
        t.hits.append(self._frame)
        if o.anchored:
            t.placed.append(self._frame)
        t.detection = o.det_id
        self._add_stock(t, o)
        self._add_track_probabilities(t, o)
        self._follow_line_track(t, o)

    def _start(self, o: Observation, time_s: float) -> None:
        t = CarTrack(self._next_id, o.track_id, np.array([o.s_m, 0.0]),
                     np.diag([o.s_sigma_m**2, self.settings.initial_speed_std_mps**2]), o.lateral_m,
                     o.lateral_sigma_m**2, time_s, [self._frame], [self._frame] if o.anchored else [], detection=o.det_id,
                     shared_var=o.s_shared_sigma_m**2)
        self._next_id += 1
        self._add_stock(t, o)
        self._add_track_probabilities(t, o)
        self.tracks.append(t)

    @staticmethod
    def _follow_line_track(t: CarTrack, o: Observation) -> None:
        """Move the track onto the line track its life's evidence now favours (it started where two tracks
        merge and could be either): its chainage re-read there, by this observation's offset between them."""
        probs = t.line_track_probabilities()
        best = max(probs, key=probs.get) if probs else t.line_track
        here, there = o.chainage_on(t.line_track), o.chainage_on(best)
        if best != t.line_track and here is not None and there is not None:
            t.x = np.array([t.x[0] + (there - here), t.x[1]])
            t.line_track = best

    @staticmethod
    def _add_track_probabilities(t: CarTrack, o: Observation) -> None:
        probs = dict(o.track_probabilities)
        n_before = len(t.hits) - 1
        for k in set(probs) - set(t.line_track_loglik):
            t.line_track_loglik[k] = n_before * float(np.log(LOG_FLOOR))
        for k in t.line_track_loglik:
            t.line_track_loglik[k] += float(np.log(max(probs.get(k, 0.0), LOG_FLOOR)))

    @staticmethod
    def _add_stock(t: CarTrack, o: Observation) -> None:
        """Each observation's candidate scores into the track's log-likelihoods; a stock the observation
        does not list scores ``LOG_FLOOR`` there (one that a track has not met starts with its floor for
        every observation before)."""
        if not o.stock_scores:
            return
        scores = dict(o.stock_scores)
        for stock in set(scores) - set(t.stock_loglik):
            t.stock_loglik[stock] = t.stock_observations * float(np.log(LOG_FLOOR))
        for stock in t.stock_loglik:
            t.stock_loglik[stock] += float(np.log(max(scores.get(stock, 0.0), LOG_FLOOR)))
        t.stock_observations += 1
