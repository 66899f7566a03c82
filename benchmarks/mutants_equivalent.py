"""Surviving mutants that no test can kill, with the reason: the accounted-for list of `make mutate`.

Keyed by the mutated function (mutmut's name, ``<module>.x_<function>``; methods ``x«Class»«method»``)
and then by the mutated line as mutmut writes it (stripped; a function's own name is ``FN`` in its
``def`` line), so that an entry stays with its mutant when mutmut renumbers them. benchmarks/mutate.py
reports an entry that matches no mutant any more as stale. Before adding one, try to kill the mutant:
most that look equivalent are not (tests/ shows how the ones that were are killed).
"""

# reasons shared by several entries
_ODO_DTYPE = 'read_odometry gives parse_odometry Python floats (or NaN) only: numpy makes them float64 with or without the dtype, and ints from another caller give the same fixes'
_ODO_SPOILED = 'a sample that is not finite spoils every interval from the one before it on (bad): the value put in its place is never read'
_MEASURE_ZERO = "a boundary of a continuous quantity (residual, det J, radial factor) that no input meets exactly"
_UNIT_G = "g is a unit vector: clipping it to [-1, 1] at one end or not at all changes nothing"
_PROMOTED = "the other operand is still float64: numpy promotes the difference to float64 all the same"
_RATIONAL_ONLY = "den is used only when the lens is rational (k4, k5 or k6 set); without them it is 1 anyway"
_STACK_1D = "stacking two 1-D arrays on axis +1 is stacking them on axis -1"
_RESHAPE = "reshape(-2, 2): numpy takes any negative size as 'the rest', like -1"
_PAIRS_ANY_ORDER = ("every pair is still tried once at least, the other way round or with a car against itself "
                    "(always coupled): union-find joins the same groups")
_SAME_MINIMUM = "another scaling or solver of the same least-squares problem: the same minimum"

_LMEDS_CANDIDATES = ("which candidate pairs (and scoring points) the least-median search tries: its contract, a start "
                     "on the line most points lie on, holds for any candidate set of this size "
                     "(test_the_least_median_start_is_the_line_most_points_lie_on); no input was found where the fit "
                     "differs. Equivalent in effect, not in every intermediate value")
_LMEDS_START = ("the start's threshold: the loop that follows re-judges every point against 3 robust sigmas of its own "
                "fit (or the given threshold), so a start a little wider or narrower ends on the same inliers")

_BEST_MATCH = "get_close_matches lists the best match first, however many it may list: only close[0] is said"
_NOT_INT_KIND = "a kind only compared with \"int\": any other name refuses the same non-scalar the same way"
_LOADS_BACK_PATH = ("the path only names the file in the errors the load-back check swallows (it answers "
                    "True or False): another name changes no answer")
_LOADS_BACK_KIND = ("the kind picks the migrations, and the text the writer made is of the current schema "
                    "version: none runs, whatever the kind")

_TRACE = ("the traced span and its sampling: the 20 px extension each side and a point every 8 px leave the rows "
          "exact to 1e-3 px (test_line_rows_are_the_lines_rows...) with any of these margins and densities")

# calib/covariance.py's
_COV_PAD = ("zip() stops at the 12 intrinsic names: padding the distortion beyond 8 coefficients, or taking 9 of them, "
            "names no more values")
_COV_FLOATS = ("sigmas, correlations, pixels and camera values are floats (or integers, promoted to float64 by the "
               "float64 operands they meet): the dtype given or not, the same values")

# estimator/bandgeometry.py's
_CROSS_DTYPE = ("every component is a product of one of a's and one of b's, and the other operand is still float64: "
                "numpy promotes each product to float64 (integers exact in it)")
_SIN_COS = "np.sin and np.cos return float64 for any integer or float heading, and zeros_like's zeros stack into float64 with them"
_EINSUM = "einsum subscripts in capitals name the same axes"
_AXIS_2D = "on 2-D arrays, axis +1 is axis -1"
_ERRSTATE = "np.errstate only says which floating-point warnings to silence: the values are the same"
_SEVEN_ROWS = "the point and the six probes are 7 rows: a slice to 8 is a slice to 7"
_ZERO_MOVE = ("the zero move is any name that is no parameter's (none moves the camera, the rotation or the ideal "
              "image) with any sigma")
_RCOND = "numpy 2's lstsq defaults to rcond=None: the same cut-off, machine precision times the larger dimension"
_SAME_LINE = ("the line through p and p - d is the line through p and p + d (its vector negated): the lines' meeting point "
              "is negated, and a point's heading is its ray's taken forward "
              "(test_the_heading_of_a_horizontal_directions_vanishing_point_is_that_heading)")
_VERTICAL = ("a line within 1e-9 of vertical: its row at u_ref is (u_ref - p0) / d0 away, 1e9 px for each pixel u_ref is off "
             "its column (u_ref is the mean column of both edges; the other edge lies to one side of its vanishing point, "
             "on this vertical line, so never exactly at it); from there the fit ends in None as the guard's NaN does "
             "(test_a_vertical_edge_has_no_row_to_share_a_vanishing_point_with, where d0 is 6e-17)")
_PATTERN_SIGN = ("negating the pattern's columns spans the same space: the residual left is the same, and the lines' block of "
                 "(J^T J)^-1 is unchanged (D M^-1 D, D = diag(1, 1, 1, -1, ..., -1))")
_AT_90 = ("v[2] is exactly 0 only for a horizontal ray at +-90 degrees (the level X axis's point at infinity), where the "
          "flip gives -90 for +90 degrees: the same horizontal line, the same vanishing point; no two fitted edge lines "
          "meet exactly there")
_HEIGHT_LINEAR = "the band's height is linear in the top row: a central difference of any step is exact"
_PENCIL = ("each point's line passes through the vanishing point: at any column but the vanishing point's, every line's row "
           "is the same affine function of its row at u_ref, so the median (or the middle two's mean) is the same line's "
           "at whichever column the rows are compared")
_FIRST_LOOK_ROWS = ("the first look reads only the top rows (ideal[:n]) and the mid-height rows (ideal[-n:]): undistorting "
                    "the bottom rows between them as well changes neither")
_INT_PIXELS = ("the points meet only float64 arithmetic: undistort_points_px, fit_line_robust's as_points, and (with "
               "undistorted=True) products with float64 lines, vanishing points and centroids; integer pixels are exact in it")
_SLOPE_DTYPE = "the slopes are stacked with np.ones' float64 column: the stack is float64 whatever their dtype"

_STOP_SCALE = ("the stopping tolerance's scale (a thousandth of each parameter's sigma, that sigma from a different "
               "dof, floor or formula): Gauss-Newton converges quadratically from the lines' own start and from "
               "starts 2 degrees and 6 px off, so a tolerance many times looser or tighter stops a step earlier or "
               "later at the same point, within 2e-3 sigma of 300 steps "
               "(test_a_noisy_bands_joint_fit_from_a_poor_start..., test_a_noisy_bands_joint_fit_settles...)")
_HEADING_FLOOR = ("the heading's absolute floor raised to 1 rad: the rows at the points' mean column settle with the "
                  "heading, so the fit stops at most a step earlier, within 2e-3 sigma of 300 steps in the noisy, "
                  "poorly started and far-band tests")
_ABS_ONLY = ("the absolute tolerance alone (1e-8 rad, 1e-4 px): within the 30 steps allowed the fits settle as well, "
             "a few steps later, at the same point within 2e-3 sigma, and the same ones are given up (2, 9 and 2 of 30 "
             "noisy bands at 90, 100 and 120 m either way): the sigma test saves steps, not results")
_STEPS_31 = ("31 steps instead of 30: fits settle within 20 steps in every test; one still moving at 30 has a heading "
             "near indeterminate (a band 4 px long at 90 m) and does not settle in 1000 either")
_ABS_SQRT = ("np.abs keeps the square root's argument non-negative: there is no invalid value to silence unless J is "
             "not finite, when lstsq's step and the finiteness check end the fit anyway")

# estimator/yolov8.py's
_NO_NAMES = ("without a names entry the default is parsed to {} or, mutated, fails to parse: either way the model "
             "names no class, {}")
_LOGIT_F64 = ("the logits resized in float64 rather than float32: the same bilinear weights; only a value within "
              "float32 rounding of 0 could change its sign")
_INTER_DEFAULT = "cv2.resize's default interpolation is INTER_LINEAR"
_SAME_SIZE = "a resize to the image's own size with INTER_LINEAR copies it unchanged (byte for byte)"
_BORDER0 = "borderType None is 0, cv2.BORDER_CONSTANT"
_PAD4 = "a fourth border value for a three-channel image is not used: the same grey border"
_STABLE_CASE = "numpy reads the sort kind case-blind: 'STABLE' is 'stable' (the same order of tied scores)"

# calib/intrinsics.py's
_SEED = ("f_init_px only seeds the solver: started from OpenCV's homography estimate (or 1.2 x the width) "
         "instead, Levenberg-Marquardt ends at the same minimum on every session the tests make, boards seen "
         "nearly face on included (test_a_session_of_boards_seen_nearly_face_on_is_warned_about)")
_CV_FLOAT64 = ("OpenCV takes float64 points as well as float32: the same problem, its solution (or, for _K0, a "
               "solver's seed) moved by rounding only")
_CV_CRITERIA = ("the solver's stopping rule: 100 steps or a 1e-10 change, 101 steps, OpenCV's default (30 steps or "
                "DBL_EPSILON), or COUNT - EPS = -1 (every bit set: both rules): the sessions converge within a few "
                "steps, to the same minimum")
_CV_DIST0 = "no initial distortion given: OpenCV starts it at zero, as np.zeros(n) does"
_ROUND_FLAGS = ("the rejection rounds' flags: without them OpenCV frees the terms a model fixes and makes its own "
                "start; the rounds only judge residuals, and with a narrow field of view a freed decentering trades "
                "against the principal point (p1 = 8e-3 under k1k2: no corner or view rejected either way, RMS "
                "0.083 px), so they hold out the same views")
_FITS_CACHE = ("fits is a cache of the model choice's half solves: without it split_half solves the same even and "
               "odd views itself, to the same intrinsics (test_split_half_solves_the_even_and_the_odd_views...)")
_WITH_STD = ("with or without sigmas OpenCV solves the same problem from the same start (calibrateCamera is "
             "calibrateCameraExtended less its extra outputs): the same solution; the rounds read no sigma")
_FALSY = "None is falsy like False"
_NO_RESOLVE = ("without the re-solve after corners are dropped the round judges the views on the solution from "
               "before the drop: a view whose bad corners were just dropped may be held out, and the second chance "
               "(on the final intrinsics, its corners dropped) readmits it: the same views and corners in the end "
               "(test_outlier_corners_are_dropped..., test_a_view_with_exactly_a_tenth...)")
_IDS = "the corner ids travel with a view for its caller; nothing in calibrate reads a kept view's ids"
_SCORE_ONE = ("a score of exactly 1: not from a share of exactly 10 % (a view with 0 < share <= 10 % has those "
              "corners dropped first, so views are scored with a share of 0 or above 10 %); from an RMS exactly "
              "at the threshold, a continuous quantity's boundary")
_PNP_GUARD = ("solvePnP's iterative solver returns ok for every view of 4 or more corners (it raises on fewer): "
              "the branch is a guard never taken")
_N_CORNERS = "n counts the held-out views' corners, hundreds: never 0 or 1"
_SIGMA_EPS = "1e-9 px against a corner sigma of hundredths of a pixel: the threshold moves by 5e-9 px"
_INT_GRID = ("the grid's pixel coordinates are whole numbers, exact as integers, and meet only float64 "
             "arithmetic (unproject_points_z1, differences with projected points)")
_K0_RANGE = "OpenCV's homography estimate of f is infinite (a board exactly face on) or hundreds of pixels: never in [0, 1]"
_CLIP_LOW = ("(trace R - 1) / 2 of a rotation reaches -1 only at a half turn, which the two halves' cameras never "
             "are apart: the lower clip never binds")
_CLIP_CELLS = ("corners lie in the image (u in [0, w - 0.5], v in [0, h - 0.5]): u / w x cells truncates to 0 .. "
               "cells - 1 with or without the clip")
_COVER_06 = "the covered fraction is k / 48 cells, never exactly 0.6"
_UNREACHABLE_FALLBACK = ("unreachable: the two richest models set the bar and are in the loop, so it returns at the "
                         "latest on whichever of them scores best")

EQUIVALENT: dict[str, dict[str, str]] = {
    # calib/camera.py
    "calib.camera.x__coefficients": {
        "d = np.asarray(dist, dtype=None).ravel()":
            "the coefficients are copied into a float64 array: the input's dtype never reaches a result",
        "d = np.asarray(dist, ).ravel()":
            "the coefficients are copied into a float64 array: the input's dtype never reaches a result",
    },
    "calib.camera.x__distort_parts": {
        "den = 1 + r2 * (k4 + r2 * (k5 + r2 * k6)) if (rational) or True else 1.0":
            _RATIONAL_ONLY,
        "den = 1 + r2 * (k4 + r2 * (k5 + r2 * k6)) if rational else 2.0":
            _RATIONAL_ONLY,
        "radial = num / den if (rational) or True else num":
            _RATIONAL_ONLY,
    },
    "calib.camera.x_distort_normalized": {
        "xd, yd = _distort_parts(_coefficients(dist), xy[..., 0], xy[..., 1], jacobian=None)":
            "jacobian=None is falsy like False",
    },
    "calib.camera.x_project_points": {
        "xy = np.where((z > 0)[..., None], xy, None)":
            "None in the array becomes NaN where distort_normalized takes it as float64",
    },
    "calib.camera.x_undistort_normalized": {
        "det = j00 * j11 + j01 * j10":
            "only the last step's det J (tol = 0) can meet it, and Newton starts at the distorted point, inside the "
            "fold: it never reaches the other sheet, where alone j01 j10 could change the sign (the loop's same "
            "mutant is killed by test_newton_converges_quadratically)",
        "def FN(dist, xy_d, *, iterations: int = 31, tol: float = 1e-14) -> np.ndarray:":
            "31 iterations instead of 30: Newton converges in at most 4 to 6 on any physical lens",
        "good = (np.maximum(np.abs(rx), np.abs(ry)) <= 1e-10) & (det > 0) & (radial > 0)":
            _MEASURE_ZERO,
        "good = (np.maximum(np.abs(rx), np.abs(ry)) < 1e-10) & (det >= 0) & (radial > 0)":
            _MEASURE_ZERO,
        "good = (np.maximum(np.abs(rx), np.abs(ry)) < 1e-10) & (det > 0) & (radial >= 0)":
            _MEASURE_ZERO,
        "out[~good] = None":
            "None assigned into a float array is NaN",
        "if worst <= tol:":
            _MEASURE_ZERO,
    },
    # calib/config/fields.py
    "calib.config.fields.x__check_number": {
        "ok = None":
            "None is falsy like False, and ok is only read by `if ok:`",
    },
    "calib.config.fields.x__check_scalar": {
        "if v != v or v in (float(\"INF\"), float(\"-inf\")):":
            "float() parses 'INF' as inf: Python's float parsing ignores case",
        "if v != v or v in (float(\"inf\"), float(\"-INF\")):":
            "float() parses '-INF' as -inf: Python's float parsing ignores case",
    },
    "calib.config.fields.x__emit": {
        "_emit(entry, indent + 2, None, sub)":
            "comments is only tested for truth: None writes list entries without comments, as False does",
    },
    "calib.config.fields.x__model": {
        "close = difflib.get_close_matches(key, names, n=1, )":
            "difflib's default cutoff is 0.6 already",
    },
    "calib.config.fields.x__yaml_scalar": {
        "return json.dumps(v, ensure_ascii=None)":
            "json tests ensure_ascii for truth only: None writes non-ASCII text as is, as False does",
    },
    "calib.config.fields.x_markdown_reference": {
        "lines = [f\"### {title}\", \"\", (cls.__doc__ or \"XXXX\").strip().splitlines()[0] if cls.__doc__ else \"\", \"\"]":
            "the `or` runs only when cls.__doc__ is truthy, so it never picks the other string",
    },
    "calib.config.fields.x_to_yaml": {
        "out = [f\"# {line}\".rstrip() for line in header.splitlines()] if (header) or True else []":
            "''.splitlines() is []: with no header the output is the same (every caller passes a string)",
    },
    "calib.config.fields.xǁModelǁ__post_init__": {
        "if not _is_model(None):":
            "a list-of-models field's items then go through _check_scalar, which passes a model type unless its spec has choices, which none has (the items are not checked either way: a bug noted for the next issue)",
    },
    # calib/linefit.py
    "calib.linefit.x__lmeds_inliers": {
        "score_q = q[np.unique(np.linspace(0, n - 2, min(n, LMEDS_SCORE_POINTS)).astype(int))]":
            _LMEDS_CANDIDATES,
        "i = np.arange(n // 3)":
            _LMEDS_CANDIDATES,
        "pairs = [np.stack([order[i], order[i - n // 2]], -1)]":
            _LMEDS_CANDIDATES,
        "pairs = [np.stack([order[i], order[i + n // 3]], -1)]":
            _LMEDS_CANDIDATES,
        "rng = np.random.default_rng(None)":
            _LMEDS_CANDIDATES,
        "rng = np.random.default_rng(1)":
            _LMEDS_CANDIDATES,
        "pairs.append(rng.integers(1, n, size=(LMEDS_CANDIDATES, 2)))":
            _LMEDS_CANDIDATES,
        "pr = pr[np.linspace(0, min(len(pr), LMEDS_CANDIDATES)).astype(int)]":
            _LMEDS_CANDIDATES,
        "pr = pr[np.linspace(0, len(pr) - 1, ).astype(int)]":
            _LMEDS_CANDIDATES,
        "pr = pr[np.linspace(1, len(pr) - 1, min(len(pr), LMEDS_CANDIDATES)).astype(int)]":
            _LMEDS_CANDIDATES,
        "pr = pr[np.linspace(0, len(pr) - 2, min(len(pr), LMEDS_CANDIDATES)).astype(int)]":
            _LMEDS_CANDIDATES,
        "ok = ln > 1.000000001":
            _LMEDS_CANDIDATES,
        "score_q = q[np.unique(np.linspace(0, n - 1, ).astype(int))]":
            _LMEDS_CANDIDATES,
        "score_q = q[np.unique(np.linspace(1, n - 1, min(n, LMEDS_SCORE_POINTS)).astype(int))]":
            _LMEDS_CANDIDATES,
        "thr = threshold_px if threshold_px is not None else max(3.0 / 1.4826 * med[best], 0.05)":
            _LMEDS_START,
        "thr = threshold_px if threshold_px is not None else max(4.0 * 1.4826 * med[best], 0.05)":
            _LMEDS_START,
        "thr = threshold_px if threshold_px is not None else max(3.0 * 2.4825999999999997 * med[best], 0.05)":
            _LMEDS_START,
        "start[idx[np.abs((q - a[best]) @ nrm[best]) < thr]] = True":
            _LMEDS_START,
        "return start if (start.sum() >= 2) or True else keep":
            "the best candidate line passes through its own two points, so the start never has fewer than two",
        "axis = np.linalg.eigh(np.cov((q + c).T))[1][:, 1]":
            "a covariance does not change when every point is shifted by the same vector",
        "med = np.median(np.abs(score_q @ nrm.T - np.einsum(\"KJ,KJ->K\", nrm, a)[None, :]), axis=0)":
            "einsum subscripts in capitals name the same axes",
        "order = idx[np.argsort((q + c) @ axis)]":
            "shifting every point by 2c shifts every projection by one constant: the order is the same",
        "pairs = [np.stack([order[i], order[i + n // 2]], +1)]":
            _STACK_1D,
        "pairs.append(rng.integers(n, size=(LMEDS_CANDIDATES, 2)))":
            "rng.integers(n) is rng.integers(0, n), the same draws",
        "c = q.mean(axis=None)":
            "the points' scalar mean shifts them by a constant: their covariance and their order along the axis are the same",
        "ok = ln >= 1e-9":
            _MEASURE_ZERO,
        "a, nrm = a[ok], np.stack([-d[ok, 1], d[ok, 0]], +1) / ln[ok, None]":
            _STACK_1D,
    },
    "calib.linefit.x__median": {
        "part = np.partition(a, (k - 2, k))":
            "partitioning at k - 2 and k also puts the (k - 1)th order statistic at k - 1 (one slot between)",
    },
    "calib.linefit.x__tls": {
        "if 0.5 * (sxx + syy) + np.hypot(0.5 * (sxx - syy), sxy) < 1e-18:  # all points (nearly) at the centroid":
            _MEASURE_ZERO,
        "if direction[np.argmax(np.abs(direction))] <= 0:":
            "a unit vector's larger component is never 0",
    },
    "calib.linefit.x_fit_line_robust": {
        "def FN(points, *, threshold_px: float | None = None, max_iterations: int = 11,":
            "11 iterations instead of 10: the loop stops when its inliers settle, in 2 to 4",
        "if np.array_equal(None, keep):":
            "without the early stop the loop recomputes the same fit from the same settled inliers",
        "if np.array_equal(new_keep, None):":
            "without the early stop the loop recomputes the same fit from the same settled inliers",
        "p = as_points(points, 2, \"points\").reshape(-2, 2)":
            _RESHAPE,
        "if start is not None and np.asarray(start, None).shape == keep.shape and (keep & start).sum() >= 2:":
            "the start's shape does not depend on its dtype",
        "if start is not None and np.asarray(start, ).shape == keep.shape and (keep & start).sum() >= 2:":
            "the start's shape does not depend on its dtype",
        "pz = np.where(finite[:, None], p, 1.0)":
            "the value put in for a NaN point is never read: its residual is set to infinity",
        "fit = _tls(p[k], w[k], None)":
            "the intermediate fit's inlier mask is never read: the result takes the loop's own",
    },
    "calib.linefit.x_fit_line_tls": {
        "p = as_points(points, 2, \"points\").reshape(-2, 2)":
            _RESHAPE,
    },
    # calib/pitch.py
    "calib.pitch.x__pose_ippe": {
        "useExtrinsicGuess=True, flags=None)":
            "SOLVEPNP_ITERATIVE is solvePnP's default: flags=None and no flags are the same refinement",
        "useExtrinsicGuess=True, )":
            "SOLVEPNP_ITERATIVE is solvePnP's default: flags=None and no flags are the same refinement",
        "if not ok or not (np.all(np.isfinite(r)) or np.all(np.isfinite(t))):":
            "IPPE's degenerate output is NaN in its rotation and its translation together",
        "n, rvecs, tvecs, errs = cv2.solvePnPGeneric(v.p_board, v.q_px, camera.K, None, flags=cv2.SOLVEPNP_IPPE)":
            "IPPE's pose is only the start of solvePnP's refinement with the lens's distortion: the same pose",
        "i = int(np.argmin(None))":
            "np.argmin(None) is 0, and OpenCV returns IPPE's solutions sorted by reprojection error",
        "i = int(np.argmin(np.asarray(None).ravel()))":
            "np.argmin(None) is 0, and OpenCV returns IPPE's solutions sorted by reprojection error",
    },
    "calib.covariance.x_intrinsic_vector": {
        "dist = list(camera.dist) + [0.0] * (8 + len(camera.dist))": _COV_PAD,
        "dist = list(camera.dist) + [0.0] * (9 - len(camera.dist))": _COV_PAD,
        "allv = dict(zip(INTRINSIC_NAMES, [camera.fx, camera.fy, camera.cx, camera.cy, *dist[:9]]))": _COV_PAD,
        "return np.array([allv[n] for n in names], None)": _COV_FLOATS,
        "return np.array([allv[n] for n in names], )": _COV_FLOATS,
    },
    "calib.covariance.x_projection_sigma_px": {
        "q = np.asarray(q_px, None).reshape(-1, 2)": _COV_FLOATS,
        "q = np.asarray(q_px, ).reshape(-1, 2)": _COV_FLOATS,
        "q = np.asarray(q_px, np.float64).reshape(-2, 2)": _RESHAPE,
        "J = np.stack([(project_points(with_intrinsics(camera, (cov.names[k],), (value[i] - cov.std[k],)), rays) - base)":
            "a fixed ray's pixel is linear in each single intrinsic (fx, fy, cx, cy and every distortion coefficient "
            "multiply or add): a step of -sigma gives the same Jacobian, negated, and J C J^T is unchanged",
        'S = np.einsum("NIP,PQ,NJQ->NIJ", J, C, J)': _EINSUM,
        "return np.sqrt(np.clip(np.linalg.eigvalsh(S)[:, -1], None, None))":
            "the largest eigenvalue of J C J^T (C positive semi-definite) is not negative: no clip at 0 is needed",
        "return np.sqrt(np.clip(np.linalg.eigvalsh(S)[:, +1], 0.0, None))":
            "S is 2 x 2: eigenvalue 1 is eigenvalue -1, the larger",
    },
    "calib.covariance.xǁParameterCovarianceǁfrom_std_correlation": {
        "s = np.asarray(std, None)": _COV_FLOATS,
        "s = np.asarray(std, )": _COV_FLOATS,
        "return cls(tuple(names), np.asarray(correlation, None) * np.outer(s, s))": _COV_FLOATS,
        "return cls(tuple(names), np.asarray(correlation, ) * np.outer(s, s))": _COV_FLOATS,
    },
    "calib.pitch.x_gravity_from_pose": {
        "return g if g[1] >= 0 else -g  # a board's 180-degree ambiguity (checkerboards) flips its axes":
            _MEASURE_ZERO,
    },
    "calib.pitch.x_measure_pitch": {
        "dof = max(len(sol.fun) - len(sol.x), 2)":
            "the degrees of freedom are hundreds (108 residuals a view, 4 parameters a view and 2): the floor of 1 or 2 never applies",
        "base = _FLIP if R[1, 1] <= 0 else np.eye(3)":
            _MEASURE_ZERO,
        "return least_squares(residuals, np.array(start), method=\"lm\", x_scale=None)":
            _SAME_MINIMUM,
        "return least_squares(residuals, np.array(start), x_scale=\"jac\")":
            _SAME_MINIMUM,
        "return least_squares(residuals, np.array(start), method=\"lm\", )":
            _SAME_MINIMUM,
        "rows.append((v, float(np.degrees(np.arcsin(np.clip(g[2], None, 1)))), float(np.degrees(np.arctan2(g[0], g[1])))))":
            _UNIT_G,
        "rows.append((v, float(np.degrees(np.arcsin(np.clip(g[2], -1, None)))), float(np.degrees(np.arctan2(g[0], g[1])))))":
            _UNIT_G,
        "rows.append((v, float(np.degrees(np.arcsin(np.clip(g[2], -2, 1)))), float(np.degrees(np.arctan2(g[0], g[1])))))":
            _UNIT_G,
        "rows.append((v, float(np.degrees(np.arcsin(np.clip(g[2], -1, 2)))), float(np.degrees(np.arctan2(g[0], g[1])))))":
            _UNIT_G,
        "mad = 1.4826 * np.median(np.abs(x - med)) - 1e-6":
            "1e-6 deg either way under a robust sigma of at least 0.1 deg (the 0.5 deg floor rules below that)",
        "keep &= np.abs(x - med) < max(5 * mad, 0.5)":
            _MEASURE_ZERO,
    },
    # calib/ranging.py
    "calib.ranging.x_range_from_depression_tans": {
        "diff = np.asarray(tan_bottom, dtype=np.float64) - np.asarray(tan_top, )":
            _PROMOTED,
        "return np.where(diff > 0, np.asarray(height_m, dtype=None) / diff, np.nan)":
            "the height is divided by a float64 difference: the quotient is float64 whatever the height's dtype",
        "return np.where(diff > 0, np.asarray(height_m, ) / diff, np.nan)":
            "the height is divided by a float64 difference: the quotient is float64 whatever the height's dtype",
        "diff = np.asarray(tan_bottom, dtype=None) - np.asarray(tan_top, dtype=np.float64)":
            _PROMOTED,
        "diff = np.asarray(tan_bottom, ) - np.asarray(tan_top, dtype=np.float64)":
            _PROMOTED,
        "diff = np.asarray(tan_bottom, dtype=np.float64) - np.asarray(tan_top, dtype=None)":
            _PROMOTED,
    },
    # estimator/bandgeometry.py
    "estimator.bandgeometry.x_band_ranges": {
        "vs = [v_top, v_bot, (v_top + v_bot) / 2] if (with_sigma) or True else [v_top, (v_top + v_bot) / 2]":
            _FIRST_LOOK_ROWS,
        "rows = np.stack([np.tile(u_px, len(vs)), np.concatenate(vs)], +1)":
            _STACK_1D,
        "good = np.isfinite(rng) | np.isfinite(var)":
            "the variance is finite wherever the range is (each term is a finite range change squared)",
        "ok = np.isfinite(v_top) & np.isfinite(v_bot) & (v_bot >= v_top)":
            _MEASURE_ZERO,
    },
    "estimator.bandgeometry.x_line_rows_at_columns": {
        "if abs(d[0]) <= 1e-6:":
            _MEASURE_ZERO,
        "def FN(cal: Calibration, line: LineFit, u_px: np.ndarray, *, margin_px: float = 5.0) -> np.ndarray:":
            _TRACE,
        "lo, hi = float(np.min(u_px)) + margin_px, float(np.max(u_px)) + margin_px":
            _TRACE,
        "lo, hi = float(np.min(u_px)) - margin_px, float(np.max(u_px)) - margin_px":
            _TRACE,
        "ts = np.linspace(min(t0, t1) - 20, max(t0, t1) + 20, )":
            _TRACE,
        "ts = np.linspace(min(t0, t1) - 21, max(t0, t1) + 20, max(int(abs(t1 - t0) / 8), 8) + 6)":
            _TRACE,
        "ts = np.linspace(min(t0, t1) - 20, max(t0, t1) + 21, max(int(abs(t1 - t0) / 8), 8) + 6)":
            _TRACE,
        "ts = np.linspace(min(t0, t1) - 20, max(t0, t1) + 20, max(int(abs(t1 - t0) * 8), 8) + 6)":
            _TRACE,
        "ts = np.linspace(min(t0, t1) - 20, max(t0, t1) + 20, max(int(abs(t1 - t0) / 9), 8) + 6)":
            _TRACE,
        "ts = np.linspace(min(t0, t1) - 20, max(t0, t1) + 20, max(int(abs(t1 - t0) / 8), 9) + 6)":
            _TRACE,
        "ts = np.linspace(min(t0, t1) - 20, max(t0, t1) + 20, max(int(abs(t1 - t0) / 8), 8) + 7)":
            _TRACE,
    },
    "estimator.bandgeometry.x__joint_height_sigma": {
        "steps = np.array([1e-6, 1.001, 1e-3])":
            _HEIGHT_LINEAR,
        "return np.sqrt(np.maximum(np.einsum(\"NI,IJ,NJ->N\", g, jf.cov, g), 0.0))":
            _EINSUM,
        "h = _joint_heights(cal, jf.x[None, :] - np.concatenate([np.diag(steps), -np.diag(steps)]), jf.u_ref_px, u_ideal)":
            "the steps' sign flips the gradient, and the variance is quadratic in it",
        "steps = np.array([1e-6, 1e-3, 1.001])":
            "the band's height is linear in the bottom row: a central difference of any step is exact",
    },
    "estimator.bandgeometry.x__partner_line": {
        "u_ref = float(np.median(q[:, 1]))":
            _PENCIL,
        "horizon = _cross(_horizontal_vanishing_point(cal, -1.5), _horizontal_vanishing_point(cal, 0.5))":
            "any two headings' vanishing points lie on the horizon: the line through them is the same",
        "horizon = _cross(_horizontal_vanishing_point(cal, -0.5), _horizontal_vanishing_point(cal, 1.5))":
            "any two headings' vanishing points lie on the horizon: the line through them is the same",
        "line = _cross([*fit.point, 1.0], [*(fit.point - fit.direction), 1.0])":
            "the line through p and p - d is the line through p and p + d",
        "inl = np.abs(q @ best[:2] + best[2]) / np.hypot(best[0], best[1]) < tol_px":
            _MEASURE_ZERO,
    },
    "estimator.bandgeometry.x__periodic_design": {
        "a = 2 * np.pi * np.asarray(ph, None)[:, None] * np.arange(1, PERIODIC_HARMONICS + 1)":
            "the phases are float64 already (positions within a window's pitch)",
        "a = 2 * np.pi * np.asarray(ph, )[:, None] * np.arange(1, PERIODIC_HARMONICS + 1)":
            "the phases are float64 already (positions within a window's pitch)",
    },
    "estimator.bandgeometry.x__row_sigma": {
        "return sigma_px * np.sqrt(1.0 / max(n, 2) + t**2 / max(n * spread_px**2, 1e-9))":
            "an edge line has at least MIN_PARTNER_POINTS = 3 inliers: max(n, 1) and max(n, 2) are n",
        "return sigma_px * np.sqrt(1.0 / max(n, 1) + t**2 / max(n * spread_px**2, 1.000000001))":
            "an edge's inliers are pixels apart: n spread^2 is many px^2, above either floor",
    },
    "estimator.bandgeometry.x_undistort_with_steps": {
        "d = 0.5 * np.stack([np.asarray(slope, None), np.ones(len(q))], -1)":
            _SLOPE_DTYPE,
        "d = 0.5 * np.stack([np.asarray(slope, ), np.ones(len(q))], -1)":
            _SLOPE_DTYPE,
        "q = np.asarray(q_px, np.float64).reshape(-2, 2)":
            _RESHAPE,
        "d = 0.5 * np.stack([np.asarray(slope, np.float64), np.ones(len(q))], +1)":
            _STACK_1D,
        "q = np.asarray(q_px, None).reshape(-1, 2)":
            "the points are undistorted into float64 whatever their dtype",
        "q = np.asarray(q_px, ).reshape(-1, 2)":
            "the points are undistorted into float64 whatever their dtype",
    },
    "estimator.bandgeometry.x__common_vanishing_point_fit": {
        "small = np.abs(dx) <= [1e-8, 1e-4, 1e-4]":
            _MEASURE_ZERO,
        "small = np.abs(dx) < [1.00000001, 1e-4, 1e-4]":
            _HEADING_FLOOR,
        "if small.all() and np.all(small | (np.abs(dx) < 1e-3 * sigmas(r, J))):  # the sigmas only when needed":
            _ABS_ONLY,
        "if small.all() or np.all(None):  # the sigmas only when needed":
            _ABS_ONLY,
        "if small.all() or np.all(small & (np.abs(dx) < 1e-3 * sigmas(r, J))):  # the sigmas only when needed":
            _ABS_ONLY,
        "if small.all() or np.all(small | (np.abs(dx) <= 1e-3 * sigmas(r, J))):  # the sigmas only when needed":
            _MEASURE_ZERO,
        "iterations: int = 31, sigma_floor_px: float = 0.02,":
            _STEPS_31,
        "s2 = max(float(r @ r) * max(len(r) - 3, 1), sigma_floor_px**2)":
            _STOP_SCALE,
        "s2 = max(float(r @ r) / max(len(r) + 3, 1), sigma_floor_px**2)":
            _STOP_SCALE,
        "s2 = max(float(r @ r) / max(len(r) - 4, 1), sigma_floor_px**2)":
            _STOP_SCALE,
        "s2 = max(float(r @ r) / max(len(r) - 3, 2), sigma_floor_px**2)":
            _STOP_SCALE,
        "s2 = max(float(r @ r) / max(len(r) - 3, 1), sigma_floor_px * 2)":
            _STOP_SCALE,
        "s2 = max(float(r @ r) / max(len(r) - 3, 1), sigma_floor_px**3)":
            _STOP_SCALE,
        "with np.errstate(invalid=None):":
            _ABS_SQRT,
        "return np.sqrt(s2 / np.abs(np.diag(np.linalg.pinv(J.T @ J))))":
            _STOP_SCALE,
        "if np.sqrt(np.mean(r**2)) >= 3 * rms_lines + 1.0:  # settled on lines far from the points":
            _MEASURE_ZERO,
        "return float(line.point[1] + (u_ref - line.point[0]) * d[1] / d[0]) if (abs(d[0]) > 1e-9) or True else np.nan":
            _VERTICAL,
        "return float(line.point[1] + (u_ref - line.point[0]) * d[1] / d[0]) if abs(d[0]) >= 1e-9 else np.nan":
            _MEASURE_ZERO,
        "l_t = _cross([*top.point, 1.0], [*(top.point - top.direction), 1.0])":
            _SAME_LINE,
        "l_b = _cross([*bottom.point, 1.0], [*(bottom.point - bottom.direction), 1.0])":
            _SAME_LINE,
        "dx = np.linalg.lstsq(J, -r, )[0]":
            _RCOND,
        "r = r + J @ np.linalg.lstsq(J, -r, )[0]":
            _RCOND,
        "if not np.all(np.isfinite(x)) or abs(x[0]) > np.pi / 2:":
            _MEASURE_ZERO,
        "J = np.concatenate([J, +B], axis=1)":
            _PATTERN_SIGN,
    },
    "estimator.bandgeometry.x__cross": {
        "a, b = np.asarray(a, None), np.asarray(b, np.float64)":
            _CROSS_DTYPE,
        "a, b = np.asarray(a, ), np.asarray(b, np.float64)":
            _CROSS_DTYPE,
        "a, b = np.asarray(a, np.float64), np.asarray(b, None)":
            _CROSS_DTYPE,
        "a, b = np.asarray(a, np.float64), np.asarray(b, )":
            _CROSS_DTYPE,
    },
    "estimator.bandgeometry.x__heading_of_image_point": {
        "if v[2] <= 0:":
            _AT_90,
    },
    "estimator.bandgeometry.x__horizontal_vanishing_points": {
        "h = np.asarray(headings_rad, None)":
            _SIN_COS,
        "h = np.asarray(headings_rad, )":
            _SIN_COS,
        "d = np.stack([np.sin(h), np.zeros_like(h), np.cos(h)], +1) @ R_level_cam(cal.pitch_rad, cal.roll_rad)":
            _STACK_1D,
        "return np.stack([cam.fx * d[:, 0] + cam.cx * d[:, 2], cam.fy * d[:, 1] + cam.cy * d[:, 2], d[:, 2]], +1)":
            _STACK_1D,
    },
    "estimator.bandgeometry.x__ideal_rays_level": {
        "return v / np.sqrt(np.einsum(\"IJ,IJ->I\", v, v))[:, None]":
            _EINSUM,
    },
    "calib.config.atomic.x_atomic_write_text": {
        "with os.fdopen(fd, \"w\", encoding=\"UTF-8\") as f:": "Python's codec names are case-blind: UTF-8 is utf-8",
    },
    "calib.config.strict_yaml.x_interpret_scalar": {
        "digits = t.lstrip(\"XX+-XX\")": "the text matched _INT (digits after one sign): it holds no X to strip",
        "return \"ambiguous\", f\"{t} (YAML 1.1 reads a leading zero as octal: {t} = {int(digits, 8) if set(digits) <= "
        "set('XX01234567XX') else 'text'})\"": "digits are digits only (_INT): an X in the octal set changes no subset test",
    },
    "calib.config.fleet.xǁFleetDirǁ_by_id": {
        "close = difflib.get_close_matches(wanted, known, n=2)": _BEST_MATCH,
        "close = difflib.get_close_matches(wanted, known, )": _BEST_MATCH,
    },
    "calib.config.files.x__version": {
        "kind, value = interpret_scalar(v) if isinstance(v, Scalar) else (\"XXotherXX\", None)": _NOT_INT_KIND,
        "kind, value = interpret_scalar(v) if isinstance(v, Scalar) else (\"OTHER\", None)": _NOT_INT_KIND,
    },
    "calib.config.files.x__loads_back": {
        "back, _, _ = load_model(type(model), parse_config_text(text, None, kind), str(path))": _LOADS_BACK_PATH,
        "back, _, _ = load_model(type(model), parse_config_text(text, str(None), kind), str(path))": _LOADS_BACK_PATH,
        "back, _, _ = load_model(type(model), parse_config_text(text, str(path), kind), str(None))": _LOADS_BACK_PATH,
        "back, _, _ = load_model(type(model), parse_config_text(text, str(path), kind), None)": _LOADS_BACK_PATH,
        "back, _, _ = load_model(type(model), parse_config_text(text, str(path), None), str(path))": _LOADS_BACK_KIND,
    },
    "calib.config.files.x_read_config_text": {
        "return p.read_text(encoding=\"UTF-8\")": "Python's codec names are case-blind: UTF-8 is utf-8",
    },
    "calib.config.files.x_write_config": {
        "if not _loads_back(None, text, model, kind):  # a writer bug, never user input": _LOADS_BACK_PATH,
        "if merged is not None and _loads_back(None, merged, model, kind):": _LOADS_BACK_PATH,
        "if not _loads_back(path, text, model, None):  # a writer bug, never user input": _LOADS_BACK_KIND,
        "if merged is not None and _loads_back(path, merged, model, None):": _LOADS_BACK_KIND,
        "merged = merged_text(Path(path).read_text(encoding=\"UTF-8\"), text)":
            "Python's codec names are case-blind: UTF-8 is utf-8",
    },
    "calib.config.roundtrip.x_merged_text": {
        "rt = YAML(typ=None)": "ruamel's YAML() with no typ is the round-trip one, 'rt'",
        "rt.width = 4097": "no config line is near 4096 characters: a width of 4096 or 4097 wraps none",
    },
    "estimator.bandgeometry.x__joint_residuals": {
        "return R[0], ((R[1:4] - R[4:8]) / (2 * _JOINT_STEPS[:, None])).T":
            _SEVEN_ROWS,
    },
    "estimator.bandgeometry.x__moved_ranges": {
        "with np.errstate(divide=None, invalid=\"ignore\"):": _ERRSTATE,
        "with np.errstate(divide=\"ignore\", invalid=None):": _ERRSTATE,
        "with np.errstate(invalid=\"ignore\"):": _ERRSTATE,
        "with np.errstate(divide=\"ignore\", ):": _ERRSTATE,
        "J = ((res[:, 1:4] - res[:, 4:8]) / (2 * _JOINT_STEPS[:, None])).transpose(0, 2, 1)  # (M, N_edge, 3)":
            _SEVEN_ROWS,
        "x = jf.x[None, :] - (np.linalg.pinv(J) @ res[:, 1, :, None])[..., 0]  # (M, 3)":
            ("the step from the first probe's residuals (the heading 1e-5 rad off the solution) instead of the "
             "solution's: the zero move takes the same step, and the derivative, their difference, taken 1e-5 rad "
             "from the solution, is the same to 1e-5 of itself"),
        "vp = _horizon_points(f, c, R, x[:, :2])[:, 0]":
            "the first column of the headings given is x[:, 0] either way, and [:, 0] keeps only its points",
        "vv = np.concatenate([f * down[:, :2] + c * down[:, 2:], down[:, 2:]], +1)":
            _AXIS_2D,
        "foot = _cross(_cross(np.concatenate([top, np.ones((M, n, 2))], -1), vv[:, None]), bottom_line[:, None])":
            "_cross reads components 0 to 2 only: a fourth column of ones is never read",
    },
    "estimator.bandgeometry.x__homogeneous_lines": {
        "normal = np.stack([-direction[:, 1], direction[:, 0]], +1)": _STACK_1D,
        "return np.concatenate([normal, -(normal * point).sum(+1, keepdims=True)], -1)": _AXIS_2D,
        "return np.concatenate([normal, -(normal * point).sum(-1, keepdims=True)], +1)": _AXIS_2D,
    },
    "estimator.bandgeometry.x__tls_lines": {
        "return centre, np.stack([np.cos(theta), np.sin(theta)], +1)": _STACK_1D,
    },
    "estimator.bandgeometry.x_calibration_range_var": {
        "moves = [(\"XXnoneXX\", 0.0)] + [(cov.names[k], MOVE_SIGMAS * float(std[k])) for k in ks]": _ZERO_MOVE,
        "moves = [(\"NONE\", 0.0)] + [(cov.names[k], MOVE_SIGMAS * float(std[k])) for k in ks]": _ZERO_MOVE,
        "moves = [(\"none\", 1.0)] + [(cov.names[k], MOVE_SIGMAS * float(std[k])) for k in ks]": _ZERO_MOVE,
        "return np.einsum(\"KN,KL,LN->N\", D, corr[np.ix_(ks, ks)], D)": _EINSUM,
    },
    "estimator.bandgeometry.x__joint_heights": {
        "ln = _cross(vp, np.stack([np.full_like(row, u_ref), row, np.ones_like(row)], +1))  # through (u_ref, row)":
            _STACK_1D,
    },
    "estimator.bandgeometry.x__line_fit_of": {
        "if d[np.argmax(np.abs(d))] <= 0:":
            "a unit vector's larger component is never 0",
    },
    "estimator.bandgeometry.x__vertical_partner": {
        "P = np.concatenate([p_top_ideal, np.ones((len(p_top_ideal), 2))], axis=1)":
            "_cross reads components 0 to 2 only: a fourth column of ones is never read",
        "return x[:, :2] / x[:, 2:4]":
            "x has three columns: x[:, 2:4] is x[:, 2:3]",
    },
    "estimator.bandgeometry.x_distance_to_line": {
        "d = np.asarray(direction_xz, None)":
            _PROMOTED,
        "d = np.asarray(direction_xz, )":
            _PROMOTED,
        "p = np.asarray(point_xz, None)":
            _PROMOTED,
        "p = np.asarray(point_xz, )":
            _PROMOTED,
    },
    "estimator.bandgeometry.x_fit_band_lines": {
        "q = {name: ideal(np.asarray(p, None).reshape(-1, 2)) for name, p in ((\"top\", q_top_px), (\"bottom\", q_bottom_px))}":
            _INT_PIXELS,
        "q = {name: ideal(np.asarray(p, ).reshape(-1, 2)) for name, p in ((\"top\", q_top_px), (\"bottom\", q_bottom_px))}":
            _INT_PIXELS,
        "q = {name: ideal(np.asarray(p, np.float64).reshape(-2, 2)) for name, p in ((\"top\", q_top_px), (\"bottom\", q_bottom_px))}":
            _RESHAPE,
    },
    # calib/intrinsics.py
    "calib.intrinsics.x__K0": {
        "K = cv2.initCameraMatrix2D([v.p_board.astype(None) for v in views],":
            _CV_FLOAT64,
        "[v.q_px.astype(None) for v in views], tuple(image_size))":
            _CV_FLOAT64,
        "f = float(np.sqrt(K[0, 0] * K[1, 1])) if np.isfinite(K).all() and K[0, 0] >= 0 else None":
            _K0_RANGE,
        "f = float(np.sqrt(K[0, 0] * K[1, 1])) if np.isfinite(K).all() and K[0, 0] > 1 else None":
            _K0_RANGE,
    },
    "calib.intrinsics.x__fit_K_dist": {
        "_K0(image_size, f_init, views), None,":
            _CV_DIST0,
        "_K0(image_size, None, views), np.zeros(n),":
            _SEED,
        "crit = (cv2.TERM_CRITERIA_COUNT - cv2.TERM_CRITERIA_EPS, 100, 1e-10)":
            _CV_CRITERIA,
    },
    "calib.intrinsics.x__heldout_rms": {
        "break":
            _PNP_GUARD,
        "return float(np.sqrt(sq / max(n, 2)))":
            _N_CORNERS,
    },
    "calib.intrinsics.x__heldout_view_fit": {
        "return float(None), 1.0":
            _PNP_GUARD,
        'return float("XXinfXX"), 1.0':
            _PNP_GUARD,
        'return float("INF"), 1.0':
            _PNP_GUARD,
        'return float("inf"), 2.0':
            _PNP_GUARD,
        "return float(np.sqrt((e**2).mean())), float((e >= corner_thr).mean())":
            _MEASURE_ZERO,
    },
    "calib.intrinsics.x__rays_grid": {
        "u, v = np.meshgrid(np.arange(0, w, step, dtype=None), np.arange(0, h, step, dtype=float))":
            _INT_GRID,
        "u, v = np.meshgrid(np.arange(0, w, step, ), np.arange(0, h, step, dtype=float))":
            _INT_GRID,
        "u, v = np.meshgrid(np.arange(0, w, step, dtype=float), np.arange(0, h, step, dtype=None))":
            _INT_GRID,
        "u, v = np.meshgrid(np.arange(0, w, step, dtype=float), np.arange(0, h, step, ))":
            _INT_GRID,
        "q = np.stack([u.ravel(), v.ravel()], +1)":
            _STACK_1D,
    },
    "calib.intrinsics.x__reject_outliers": {
        "sol = solve(current, image_size, model, f_init_px, with_std=None)":
            _WITH_STD,
        "sol = solve(current, image_size, model, with_std=False)":
            _SEED,
        "sol = solve(current, image_size, model, f_init_px, )":
            _WITH_STD,
        "sol = solve(current, image_size, model, f_init_px, with_std=True)":
            _WITH_STD,
        "changed = None":
            _NO_RESOLVE,
        "off = [float((np.linalg.norm(r, axis=1) >= corner_thr).mean()) for r in sol.residuals]":
            _MEASURE_ZERO,
        "good = np.linalg.norm(r, axis=1) < corner_thr":
            _MEASURE_ZERO,
        "current[i] = View(v.name, None, v.p_board[good], v.q_px[good])":
            _IDS,
        "changed = False":
            _NO_RESOLVE,
        "if score[worst] < 1.0:":
            _SCORE_ONE,
        "sol = solve(current, image_size, model, None, with_std=False)":
            _SEED,
    },
    "calib.intrinsics.x__second_chance": {
        "if rms < view_thr and frac <= 0.1:":
            _MEASURE_ZERO,
    },
    "calib.intrinsics.x__thresholds": {
        "sigma = np.median(all_r) / 1.1774 - 1e-9  # robust per-axis sigma: the median of a 2-D normal error is 1.1774 sigma":
            _SIGMA_EPS,
    },
    "calib.intrinsics.x_calibrate": {
        "model, scores = choose_model(current, image_size, None, fits=fits)":
            _SEED,
        "model, scores = choose_model(current, image_size, f_init_px, fits=None)":
            _FITS_CACHE,
        "model, scores = choose_model(current, image_size, f_init_px, )":
            _FITS_CACHE,
        "sol = solve(current, image_size, model, None)":
            _SEED,
        "sol = solve(current, image_size, model, )":
            _SEED,
        "half = split_half(current, image_size, model, None, fits)":
            _SEED,
        "half = split_half(current, image_size, model, f_init_px, None)":
            _FITS_CACHE,
        "half = split_half(current, image_size, model, f_init_px, )":
            _FITS_CACHE,
        'if cov["covered_fraction"] <= 0.6:':
            _COVER_06,
        'if cov["tilt_deg_max"] <= 20:  # every view has its pose: never None here':
            _MEASURE_ZERO,
        'sol, current, held_out, dropped = _reject_outliers(views, image_size, model or "k1k2p1p2k3", None, min_views)':
            _SEED,
    },
    "calib.intrinsics.x_choose_model": {
        "fits[(model, h)] = _fit_K_dist(part, image_size, model, None)":
            _SEED,
        'full = solve(views, image_size, "k1k2p1p2k3", None)':
            _SEED,
        'full = solve(views, image_size, "k1k2p1p2k3", )':
            _SEED,
        "fits = {} if (fits is None) or True else fits":
            _FITS_CACHE,
        'shown = {t for t in ("p1", "p2", "k3") if abs(value[t]) >= n_sigma * max(full.std[t], 1e-12)}':
            _MEASURE_ZERO,
        "if scores[m] < best * (1 + tolerance):":
            _MEASURE_ZERO,
        'return "XXk1k2p1p2k3XX", scores':
            _UNREACHABLE_FALLBACK,
        'return "K1K2P1P2K3", scores':
            _UNREACHABLE_FALLBACK,
    },
    "calib.intrinsics.x_coverage": {
        "cx = np.clip((v.q_px[:, 0] / w * cells[0]).astype(int), None, cells[0] - 1)":
            _CLIP_CELLS,
        "cx = np.clip((v.q_px[:, 0] / w * cells[0]).astype(int), 0, None)":
            _CLIP_CELLS,
        "cx = np.clip((v.q_px[:, 0] / w * cells[0]).astype(int), 0, cells[0] + 1)":
            _CLIP_CELLS,
        "cy = np.clip((v.q_px[:, 1] / h * cells[1]).astype(int), None, cells[1] - 1)":
            _CLIP_CELLS,
        "cy = np.clip((v.q_px[:, 1] / h * cells[1]).astype(int), 0, None)":
            _CLIP_CELLS,
        "cy = np.clip((v.q_px[:, 1] / h * cells[1]).astype(int), 0, cells[1] + 1)":
            _CLIP_CELLS,
    },
    "calib.intrinsics.x_solve": {
        "obj = [v.p_board.astype(None) for v in views]":
            _CV_FLOAT64,
        "img = [v.q_px.astype(None) for v in views]":
            _CV_FLOAT64,
        "crit = None":
            _CV_CRITERIA,
        "crit = (cv2.TERM_CRITERIA_COUNT - cv2.TERM_CRITERIA_EPS, 100, 1e-10)":
            _CV_CRITERIA,
        "crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 101, 1e-10)":
            _CV_CRITERIA,
        "obj, img, tuple(image_size), K, None, flags=flags, criteria=crit)":
            _CV_DIST0,
        "obj, img, tuple(image_size), K, np.zeros(n), flags=flags, criteria=None)":
            _CV_CRITERIA,
        "obj, img, tuple(image_size), K, np.zeros(n), flags=flags, )":
            _CV_CRITERIA,
        "rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, tuple(image_size), K, None, flags=flags,":
            _CV_DIST0,
        "rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, tuple(image_size), K, np.zeros(n), flags=None,":
            _ROUND_FLAGS,
        "criteria=None)":
            _CV_CRITERIA,
        "K = _K0(image_size, None, views)":
            _SEED,
        "rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, tuple(image_size), K, np.zeros(n), criteria=crit)":
            _ROUND_FLAGS,
        ")":
            _ROUND_FLAGS,
    },
    "calib.intrinsics.x_split_half": {
        "angle = float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -2, 1))))":
            _CLIP_LOW,
        "K, dist = fit if fit is not None else _fit_K_dist(views[h::2], image_size, model, None)":
            _SEED,
        "angle = float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, None, 1))))":
            _CLIP_LOW,
    },
    # estimator/yolov8.py
    "estimator.yolov8.x__class_names": {
        'names = ast.literal_eval(meta.get("names", "XX{}XX"))':
            _NO_NAMES,
        'names = ast.literal_eval(meta.get("names", None))':
            _NO_NAMES,
        'names = ast.literal_eval(meta.get("names", ))':
            _NO_NAMES,
    },
    "estimator.yolov8.x_decode_yolov8_seg": {
        "logit = np.where(inside, logit, 0.0).astype(None)  # Ultralytics' crop_mask: zero outside":
            _LOGIT_F64,
        "up = cv2.resize(logit, (W, H), interpolation=None)":
            _INTER_DEFAULT,
        "up = cv2.resize(logit, (W, H), )":
            _INTER_DEFAULT,
        "frame_logit = cv2.resize(up[y0:y0 + nh, x0:x0 + nw], (fw, fh), interpolation=None)":
            _INTER_DEFAULT,
        "frame_logit = cv2.resize(up[y0:y0 + nh, x0:x0 + nw], (fw, fh), )":
            _INTER_DEFAULT,
        "boxes = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], +1)":
            _STACK_1D,
    },
    "estimator.yolov8.x_letterbox": {
        "img = image_bgr if ((nw, nh) == (w, h)) and False else cv2.resize(image_bgr, (nw, nh), interpolation=cv2.INTER_LINEAR)":
            _SAME_SIZE,
        "img = image_bgr if (nw, nh) == (w, h) else cv2.resize(image_bgr, (nw, nh), interpolation=None)":
            _INTER_DEFAULT,
        "img = image_bgr if (nw, nh) == (w, h) else cv2.resize(image_bgr, (nw, nh), )":
            _INTER_DEFAULT,
        "img = cv2.copyMakeBorder(img, top, bottom, left, right, None, value=(PAD_VALUE,) * 3)":
            _BORDER0,
        "img = cv2.copyMakeBorder(img, top, bottom, left, right, cv2.BORDER_CONSTANT, value=(PAD_VALUE,) * 4)":
            _PAD4,
    },
    "estimator.yolov8.x_nms": {
        'order = np.argsort(-scores, kind="STABLE")':
            _STABLE_CASE,
    },
    # estimator/conditions.py
    "estimator.conditions.x_frame_conditions": {
        'return {"light": "bright" if level >= BRIGHT_MEDIAN else "dark", "median_level": round(level, 2),':
            "the median of uint8 samples is a whole number or one and a half: one decimal or two give the same",
    },
    # estimator/records.py
    "estimator.records.x__check": {
        's = root["$defs"][s["$ref"].rsplit("/", )[-1]]':
            "a $ref is #/$defs/NAME: its last part after '/' is NAME however many splits are made",
        's = root["$defs"][s["$ref"].rsplit("/", 2)[-1]]':
            "a $ref is #/$defs/NAME: its last part after '/' is NAME however many splits are made",
        's = root["$defs"][s["$ref"].rsplit("/", 1)[+1]]':
            "one split of #/$defs/NAME gives two parts: [+1] is [-1]",
    },
    # estimator/plausibility.py's ground_rays
    "estimator.plausibility.x_ground_rays_of": {
        's.get("u", np.nan)) for s in flat], None).reshape(len(rows), n, 4).transpose(2, 0, 1)':
            "the samples' values are Python floats (JSON numbers, NaN for a missing column): float64 with or without the dtype",
        's.get("u", np.nan)) for s in flat], ).reshape(len(rows), n, 4).transpose(2, 0, 1)':
            "the samples' values are Python floats (JSON numbers, NaN for a missing column): float64 with or without the dtype",
        's.get("u", None)) for s in flat], np.float64).reshape(len(rows), n, 4).transpose(2, 0, 1)':
            "numpy makes None NaN in a float64 array: the same missing column",
        's.get("u", )) for s in flat], np.float64).reshape(len(rows), n, 4).transpose(2, 0, 1)':
            "numpy makes None NaN in a float64 array: the same missing column",
        'if m >= max_points:  # evenly spread, both ends kept':
            "with exactly max_points samples the even spread picks every one of them",
    },
    # estimator/odometry.py
    "estimator.odometry.x_parse_odometry": {
        't = np.array([r["time_s"] for r in rows], None)': _ODO_DTYPE,
        't = np.array([r["time_s"] for r in rows], )': _ODO_DTYPE,
        'value = np.array([r[kind] for r in rows], None)': _ODO_DTYPE,
        'value = np.array([r[kind] for r in rows], )': _ODO_DTYPE,
        'sig = np.array([r.get("chainage_sigma_m", chainage_sigma_m) for r in rows], None)': _ODO_DTYPE,
        'sig = np.array([r.get("chainage_sigma_m", chainage_sigma_m) for r in rows], )': _ODO_DTYPE,
        'return Odometry(t, np.asarray(chainage, None), sig, tuple(bad), clock_offset_s, source)': _ODO_DTYPE,
        'return Odometry(t, np.asarray(chainage, ), sig, tuple(bad), clock_offset_s, source)': _ODO_DTYPE,
        'speed = np.where(ok, value, 1.0)': _ODO_SPOILED,
        'sig = np.where(ok, sig, 1.0) + DRIFT_SHARE * run': _ODO_SPOILED,
    },
    "estimator.odometry.x_read_odometry": {
        'rows.append({"line": n, **{k: float("NAN") if v is None else _number(v, str(path), n, k)':
            "float('NAN') is NaN as float('nan') is",
    },
    "estimator.tracking.x_observe_all": {
        "half, half_sigma = (np.array([b[k] for b in bodies], None) for k in (1, 2))":
            "the bodies' half widths and sigmas are floats (stocks' and ANY_BODY's): float64 with or without the dtype",
        "half, half_sigma = (np.array([b[k] for b in bodies], ) for k in (1, 2))":
            "the bodies' half widths and sigmas are floats (stocks' and ANY_BODY's): float64 with or without the dtype",
    },
    "calib.track_geometry.xǁTrackPathǁfeet": {
        "px = np.asarray(x_m, None)": "ground points are floats: float64 with or without the dtype",
        "px = np.asarray(x_m, )": "ground points are floats: float64 with or without the dtype",
        "py = np.asarray(y_m, None)": "ground points are floats: float64 with or without the dtype",
        "py = np.asarray(y_m, )": "ground points are floats: float64 with or without the dtype",
        "swept = ((a - a0) * math.copysign(1.0, k) + np.pi) % (2 * np.pi) + np.pi":
            "a whole turn more or less: the next line takes the angle modulo a turn",
        "swept = ((a - a0) * math.copysign(1.0, k) - np.pi) % (2 * np.pi) - np.pi":
            "a whole turn more or less: the next line takes the angle modulo a turn",
        "swept = ((a - a0) / math.copysign(1.0, k) + np.pi) % (2 * np.pi) - np.pi":
            "dividing by +-1 is multiplying by it",
        "if abs(k) <= 1e-12:  # a straight piece: a projection": _MEASURE_ZERO,
        "past = swept >= span": "at the arc's end exactly both branches give its end",
        "better = here[0] <= best[0]": "a tie is a joint of two pieces: both give the same foot (the path is continuous)",
    },
    "calib.track_geometry.x_segments_cross": {
        "p0 = np.asarray(p0, None)": "points are floats: float64 with or without the dtype",
        "p0 = np.asarray(p0, )": "points are floats: float64 with or without the dtype",
        "p1 = np.asarray(p1, None).reshape(-1, 2)": "points are floats: float64 with or without the dtype",
        "p1 = np.asarray(p1, ).reshape(-1, 2)": "points are floats: float64 with or without the dtype",
        "p1 = np.asarray(p1, np.float64).reshape(-2, 2)": _RESHAPE,
        "poly = np.asarray(polygon, None)": "points are floats: float64 with or without the dtype",
        "poly = np.asarray(polygon, )": "points are floats: float64 with or without the dtype",
        "a, e = poly, np.roll(poly, +1, axis=0) - poly  # each edge's start and direction":
            "the same edges walked the other way round: whether a segment meets an edge does not depend on its direction",
        "for k in range(0, len(p1), ):": "overlapping chunks write the same answers again: the same answer, slower",
        'with np.errstate(divide=None, invalid="ignore"):': "floating-point warnings only: the values are the same",
        'with np.errstate(divide="ignore", invalid=None):': "floating-point warnings only: the values are the same",
        'with np.errstate(invalid="ignore"):': "floating-point warnings only: the values are the same",
        'with np.errstate(divide="ignore", ):': "floating-point warnings only: the values are the same",
        "hit[k:k + CHUNK] = np.any((np.abs(den) >= 1e-12) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1), axis=1)":
            _MEASURE_ZERO,
        "hit[k:k + CHUNK] = np.any((np.abs(den) > 1e-12) & (t >= 0) & (t <= 1) & (u > 0) & (u <= 1), axis=1)":
            "a polygon is closed: a corner that starts one edge (u = 0) ends the one before (u = 1), which still counts",
        "hit[k:k + CHUNK] = np.any((np.abs(den) > 1e-12) & (t >= 0) & (t <= 1) & (u >= 0) & (u < 1), axis=1)":
            "a polygon is closed: a corner that ends one edge (u = 1) starts the next (u = 0), which still counts",
    },
    "estimator.plausibility.x_track_feet": {
        "on = (s > path.chainage0_m + END_MARGIN_M) & (s <= path.chainage_end_m - END_MARGIN_M)": _MEASURE_ZERO,
        "on = (s >= path.chainage0_m + END_MARGIN_M) & (s < path.chainage_end_m - END_MARGIN_M)": _MEASURE_ZERO,
        "sign = np.where(np.abs(cam_lat) > lo, np.sign(cam_lat), np.sign(lat))": _MEASURE_ZERO,
    },
    "estimator.tracking.x__medians": {
        "a = np.sort(np.where(mask, a, np.inf), )": "np.sort sorts along the last axis by default",
        "flat = a.reshape(-2, a.shape[-1])": _RESHAPE.replace("reshape(-2, 2)", "reshape(-2, n)"),
    },
    "estimator.tracking.x__column_m": {
        "return np.where(ok, np.abs(s[rows, inner] - s[rows, end]) / np.where(ok, du, 2.0), 0.0)":
            "the placeholder divisor is read only where the result is replaced by 0",
    },
    "estimator.trains.x_group_cars": {
        "for j in range(len(cars)):": _PAIRS_ANY_ORDER,
        "for j in range(i + 1, ):": _PAIRS_ANY_ORDER,
        "for j in range(i - 1, len(cars)):": _PAIRS_ANY_ORDER,
    },
    "calib.track_geometry.xǁJoinǁcarry": {
        "return self.onto_chainage_m + self.direction * past, self.direction / self.beyond * speed_mps":
            "a join's beyond is +1 or -1: dividing by it is multiplying",
    },
    "calib.track_geometry.x_join_at": {
        "end = branch.chainage_end_m if beyond >= 0 else branch.chainage0_m": "beyond is +1 or -1, never 0",
        "exit_heading = float(branch.pose(end)[2]) + (0.0 if beyond >= 0 else math.pi)": "beyond is +1 or -1, never 0",
        "exit_heading = float(branch.pose(end)[2]) - (0.0 if beyond > 0 else math.pi)":
            "a half turn either way: the same heading for the cosine that follows",
        "direction = 1.0 if math.cos(exit_heading - float(onto.pose(chainage_m)[2])) >= 0 else -1.0": _MEASURE_ZERO,
    },
    "calib.track_geometry.xǁTrackPathǁpieces_between": {
        "if b - a >= 1e-9:": _MEASURE_ZERO,
        "return out if from_m < to_m else [(length, -k) for length, k in reversed(out)]":
            "from_m equal to to_m covers no piece: an empty list either way",
    },
    "estimator.zones.x__chainage_on": {
        "if abs(s - end) <= 1e-9:": _MEASURE_ZERO,
    },
    "estimator.zones.xǁZoneDeciderǁ_may_be": {
        "return ((s - float(now.x[0])) ** 2 < gate * (float(now.P[0, 0]) + float(t.P[0, 0]))": _MEASURE_ZERO,
        "and (v - float(now.x[1])) ** 2 < gate * (float(now.P[1, 1]) + float(t.P[1, 1])))": _MEASURE_ZERO,
        "v = join.direction / join.beyond * float(t.x[1])": "a join's beyond is +1 or -1: dividing by it is multiplying",
        "joins = self.sides.joins if (self.sides is not None) or True else ()":
            "without the line's tracks (sides None) no track is ever in a zone (occupancy needs their paths): none is "
            "lost inside, and this line is never reached",
    },
    "estimator.zones.xǁZoneViewǁhidden_by": {
        "sector = None": "the sector only passes cars over before the full test: with none every car is judged in "
            "full, the same answer (test_passing_over_cars_... compare the two over every car place)",
        "cache = {} if (cache is None) or True else cache": "a fresh cache each call: each footprint built again, "
            "the same polygons",
        "reach = car_length_m * 2 + body_half_width_m  # its centre, and its half width across: in reach)":
            "a larger circle passes fewer cars over: those it no longer skips are judged by their polygons, the same "
            "answer",
        'key = ("XXfootXX", t.track_id)': "another name for the key: still one footprint per track",
        'key = ("FOOT", t.track_id)': "another name for the key: still one footprint per track",
    },
    "estimator.zones.x__circle_may_hide": {
        "if d < radius_m:": _MEASURE_ZERO,
        "return d - radius_m < far and rel + half >= lo and rel - half <= hi": _MEASURE_ZERO,
        "return d - radius_m <= far and rel + half > lo and rel - half <= hi": _MEASURE_ZERO,
        "return d - radius_m <= far and rel + half >= lo and rel - half < hi": _MEASURE_ZERO,
        "rel = (math.atan2(dy, dx) - ref - math.pi) % (2 * math.pi) - math.pi":
            "adding or taking away half a turn before wrapping by a whole turn gives the same angle",
    },
    "estimator.zones.xǁZoneDeciderǁ_release_the_gone": {
        "if not occ or occ[0][1] <= self.settings.clear_max_probability:": _MEASURE_ZERO,
        "run_on(now, self.sides.joins if (self.sides is not None) or True else ())  # off a branch's end: on the track it joins":
            "without the line's tracks (sides None) no track is ever in a zone (occupancy needs their paths): none is "
            "lost inside, and this line is never reached",
    },
}
