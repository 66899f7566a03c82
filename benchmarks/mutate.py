"""Mutation testing of the core modules with mutmut, one module at a time.

    .venv/bin/python benchmarks/mutate.py MODULE [--max-children 1]   # e.g. calib/camera.py
    .venv/bin/python benchmarks/mutate.py all
    .venv/bin/python benchmarks/mutate.py --report                   # README block from kept results

``make mutate MODULE=calib/camera.py`` runs it (``make mutate`` runs every core module).
Each module has a work folder of its own under ``out/mutate/<module>/`` (git-ignored):
a copy of the packages and tests (rsync, times kept, so mutmut re-tests only the
functions that changed), a ``pyproject.toml`` that tells mutmut to mutate that one
module and to select among that module's test files, and mutmut's own ``mutants/``
folder, which holds its results between runs. A stopped run continues where it left off.

Every module is run against the test files that exercise it (``CORE``): mutmut then
runs, for each mutant, only the tests that call the mutated function. The score is
killed / (mutants - equivalent): a survivor that no test can kill because the program's
output does not depend on it is listed in ``EQUIVALENT`` with its reason, and each
other survivor is a test to write. The score and the survivors go to the ``mutate``
block of benchmarks/README.md. Target (issue 16): at least 85 % in each core module.
Exit code 0 when every module that has results meets it, 3 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WORK = REPO / "out" / "mutate"
TARGET = 0.85

# module -> the test files that exercise it (those mutmut selects from)
CORE: dict[str, tuple[str, ...]] = {
    "calib/camera.py": ("tests/test_camera.py",),
    "calib/level.py": ("tests/test_level_and_ranging.py", "tests/test_level_frame.py"),
    "calib/ranging.py": ("tests/test_level_and_ranging.py",),
    "calib/linefit.py": ("tests/test_linefit.py",),
    "estimator/bandgeometry.py": ("tests/test_estimator_geometry.py",),
    "calib/pitch.py": ("tests/test_pitch.py",),
    "calib/intrinsics.py": ("tests/test_intrinsics.py", "tests/test_intrinsics_checks.py"),
    "calib/config/schema.py": ("tests/test_schema.py", "tests/test_broken_configs.py", "tests/test_strict_yaml.py"),
    "calib/config/fields.py": ("tests/test_fields.py", "tests/test_schema.py", "tests/test_broken_configs.py",
                               "tests/test_strict_yaml.py"),
    "estimator/yolov8.py": ("tests/test_yolov8.py",),
}

# Surviving mutants that no test can kill, with the reason: "module: mutant name" -> why.
# mutmut names a mutant <module>.x_<function>__mutmut_<n> (methods: x«Class»...).
_RATIONAL_ONLY = "den is used only when the lens is rational (k4, k5 or k6 set); without them it is 1 anyway"
_MEASURE_ZERO = "a boundary of a continuous quantity (residual, det J, radial factor) that no input meets exactly"
EQUIVALENT: dict[str, str] = {
    # calib/camera.py
    "calib.camera.x__coefficients__mutmut_3": "the coefficients are copied into a float64 array: the input's dtype never reaches a result",
    "calib.camera.x__coefficients__mutmut_5": "the coefficients are copied into a float64 array: the input's dtype never reaches a result",
    "calib.camera.x__distort_parts__mutmut_24": _RATIONAL_ONLY,
    "calib.camera.x__distort_parts__mutmut_32": _RATIONAL_ONLY,
    "calib.camera.x__distort_parts__mutmut_35": _RATIONAL_ONLY,
    "calib.camera.x_distort_normalized__mutmut_15": "jacobian=None is falsy like False",
    "calib.camera.x_undistort_normalized__mutmut_1": "31 iterations instead of 30: Newton converges in at most 4 to 6 on any physical lens",
    "calib.camera.x_undistort_normalized__mutmut_21": "divide='ignore' matters only for det J exactly 0 at a Newton step, which no input reaches (a fold is a curve of measure zero)",
    "calib.camera.x_undistort_normalized__mutmut_24": "divide='ignore' matters only for det J exactly 0 at a Newton step, which no input reaches (a fold is a curve of measure zero)",
    "calib.camera.x_undistort_normalized__mutmut_63": _MEASURE_ZERO,
    "calib.camera.x_undistort_normalized__mutmut_91": "the last det J is used only for its sign, which j01 j10 (small against j00 j11 on the lens's own sheet) does not change",
    "calib.camera.x_undistort_normalized__mutmut_92": "the last det J is used only for its sign: j00 / j11 has the sign of j00 j11",
    "calib.camera.x_undistort_normalized__mutmut_103": _MEASURE_ZERO,
    "calib.camera.x_undistort_normalized__mutmut_105": _MEASURE_ZERO,
    "calib.camera.x_undistort_normalized__mutmut_107": _MEASURE_ZERO,
    "calib.camera.x_undistort_normalized__mutmut_116": "None assigned into a float array is NaN",
    "calib.camera.x_project_points__mutmut_27": "for z = 0, x / z is +-inf or NaN and r2 then makes every distorted coordinate NaN, as z > 0 does",
    "calib.camera.x_project_points__mutmut_31": "None in the array becomes NaN where distort_normalized takes it as float64",
    # calib/ranging.py
    **{f"calib.ranging.x_range_from_depression_tans__mutmut_{i}":
       "the other operand is still float64: numpy promotes the difference to float64 all the same" for i in (4, 6, 8, 10)},
    **{f"calib.ranging.x_range_from_depression_tans__mutmut_{i}":
       "the height is divided by a float64 difference: the quotient is float64 whatever the height's dtype" for i in (29, 31)},
    # calib/linefit.py
    **{f"calib.linefit.x_{name}": why for name, why in {
        "fit_line_tls__mutmut_16": "reshape(-2, 2): numpy takes any negative size as 'the rest', like -1",
        "fit_line_robust__mutmut_18": "reshape(-2, 2): numpy takes any negative size as 'the rest', like -1",
        "fit_line_tls__mutmut_24": "weights of any numeric dtype give float64 sums and quotients all the same",
        "fit_line_tls__mutmut_26": "weights of any numeric dtype give float64 sums and quotients all the same",
        "fit_line_robust__mutmut_26": "weights of any numeric dtype give float64 sums and quotients all the same",
        "fit_line_robust__mutmut_28": "weights of any numeric dtype give float64 sums and quotients all the same",
        "_tls__mutmut_32": _MEASURE_ZERO,
        "_tls__mutmut_53": "a unit vector's larger component is never 0",
        "_median__mutmut_20": "partitioning at k - 2 and k also puts the (k - 1)th order statistic at k - 1 (one slot between)",
        "_lmeds_inliers__mutmut_6": "the points' scalar mean shifts them by a constant: their covariance and their order along the axis are the same",
        "_lmeds_inliers__mutmut_11": "a covariance does not change when every point is shifted by the same vector",
        "_lmeds_inliers__mutmut_16": "shifting every point by 2c shifts every projection by one constant: the order is the same",
        "_lmeds_inliers__mutmut_29": "stacking two 1-D arrays on axis +1 is stacking them on axis -1",
        "_lmeds_inliers__mutmut_38": "rng.integers(n) is rng.integers(0, n), the same draws",
        "_lmeds_inliers__mutmut_75": _MEASURE_ZERO,
        "_lmeds_inliers__mutmut_87": "stacking two 1-D arrays on axis +1 is stacking them on axis -1",
        "_lmeds_inliers__mutmut_119": "einsum subscripts in capitals name the same axes",
        "_lmeds_inliers__mutmut_142": _MEASURE_ZERO,
        "fit_line_robust__mutmut_1": "11 iterations instead of 10: the loop stops when its inliers settle, in 2 to 4",
        "fit_line_robust__mutmut_37": "the start's shape does not depend on its dtype",
        "fit_line_robust__mutmut_39": "the start's shape does not depend on its dtype",
        "fit_line_robust__mutmut_58": "the initial value is read only with max_iterations=0, which is no use of the loop",
        "fit_line_robust__mutmut_59": "the initial value is read only with max_iterations=0, which is no use of the loop",
        "fit_line_robust__mutmut_60": "the initial value is read only with max_iterations=0, which is no use of the loop",
        "fit_line_robust__mutmut_61": "the initial value is read only with max_iterations=0, which is no use of the loop",
        "fit_line_robust__mutmut_73": "the value put in for a NaN point is never read: its residual is set to infinity",
        "fit_line_robust__mutmut_93": "the intermediate fit's inlier mask is never read: the result takes the loop's own",
        "fit_line_robust__mutmut_123": "without the early stop the loop recomputes the same fit from the same settled inliers",
        "fit_line_robust__mutmut_124": "without the early stop the loop recomputes the same fit from the same settled inliers",
    }.items()},
    # estimator/bandgeometry.py
    **{f"estimator.bandgeometry.x_{name}": why for name, why in {
        "undistort_with_steps__mutmut_7": "the points are undistorted into float64 whatever their dtype",
        "undistort_with_steps__mutmut_9": "the points are undistorted into float64 whatever their dtype",
        "undistort_with_steps__mutmut_11": "reshape(-2, 2): numpy takes any negative size as 'the rest', like -1",
        "undistort_with_steps__mutmut_25": "stacking two 1-D arrays on axis +1 is stacking them on axis -1",
        "_partner_line__mutmut_12": "any two headings' vanishing points lie on the horizon: the line through them is the same",
        "_partner_line__mutmut_17": "any two headings' vanishing points lie on the horizon: the line through them is the same",
        "_partner_line__mutmut_24": "the line through p and p - d is the line through p and p + d",
        "_partner_line__mutmut_78": _MEASURE_ZERO,
        "_joint_height_sigma__mutmut_5": "the band's height is linear in the bottom row: a central difference of any step is exact",
        "_joint_height_sigma__mutmut_15": "the steps' sign flips the gradient, and the variance is quadratic in it",
        "_periodic_design__mutmut_16": "the phases are float64 already (positions within a window's pitch)",
        "_periodic_design__mutmut_18": "the phases are float64 already (positions within a window's pitch)",
        "_row_sigma__mutmut_12": "an edge line has at least MIN_PARTNER_POINTS = 3 inliers: max(n, 1) and max(n, 2) are n",
        "_row_sigma__mutmut_23": "an edge's inliers are pixels apart: n spread^2 is many px^2, above either floor",
    }.items()},
    # calib/pitch.py
    **{f"calib.pitch.x_{name}": why for name, why in {
        "gravity_from_pose__mutmut_12": _MEASURE_ZERO,
        "measure_pitch__mutmut_25": "g is a unit vector: clipping it to [-1, 1] at one end or not at all changes nothing",
        "measure_pitch__mutmut_26": "g is a unit vector: clipping it to [-1, 1] at one end or not at all changes nothing",
        "measure_pitch__mutmut_32": "g is a unit vector: clipping it to [-1, 1] at one end or not at all changes nothing",
        "measure_pitch__mutmut_33": "g is a unit vector: clipping it to [-1, 1] at one end or not at all changes nothing",
        "measure_pitch__mutmut_61": "1e-6 deg either way under a robust sigma of at least 0.1 deg (the 0.5 deg floor rules below that)",
        "measure_pitch__mutmut_72": _MEASURE_ZERO,
        "_pose_ippe__mutmut_15": "np.argmin(None) is 0, and OpenCV returns IPPE's solutions sorted by reprojection error",
        "_pose_ippe__mutmut_16": "np.argmin(None) is 0, and OpenCV returns IPPE's solutions sorted by reprojection error",
        "measure_pitch__mutmut_102": _MEASURE_ZERO,
        "measure_pitch__mutmut_157": "another scaling of the same least-squares problem: the same minimum",
        "measure_pitch__mutmut_160": "scipy's default trust-region solver on the same least-squares problem: the same minimum",
        "measure_pitch__mutmut_161": "another scaling of the same least-squares problem: the same minimum",
    }.items()},
}

# mutmut's options for a module, beside the defaults: onnxruntime's threads do not survive
# mutmut's fork of a warmed-up worker (every mutant timed out), so the decoder's mutants run
# each in a fresh process
OPTIONS: dict[str, str] = {"estimator/yolov8.py": 'process_isolation = "spawn"\n'}

COPIED = ("calib", "estimator", "sim", "tests", "fleet_configs", "docs", "README.md")
KILLED = ("killed", "timeout", "segfault", "caught by type check")  # mutmut's statuses that count as killed


def _slug(module: str) -> str:
    return module.replace("/", ".").removesuffix(".py")


def _pyproject(module: str, tests: tuple[str, ...]) -> str:
    lst = lambda xs: "[" + ", ".join(json.dumps(x) for x in xs) + "]"  # noqa: E731
    return (
        "[tool.mutmut]\n"
        f"source_paths = {lst(['calib', 'estimator', 'sim'])}\n"
        f"only_mutate = {lst([module])}\n"
        f"also_copy = {lst(['fleet_configs', 'docs', 'README.md'])}\n"
        f"pytest_add_cli_args_test_selection = {lst(list(tests))}\n"
        "pytest_add_cli_args = [\"-p\", \"no:cacheprovider\", \"-q\"]\n"
        "use_git_change_detection = false\n"
        + OPTIONS.get(module, "") +
        "\n[tool.pytest.ini_options]\naddopts = \"-ra\"\n"
    )


def _prepare(module: str) -> Path:
    tests = tuple(t for t in CORE[module] if (REPO / t).exists())
    work = WORK / _slug(module)
    work.mkdir(parents=True, exist_ok=True)
    for name in COPIED:
        _sync(REPO / name, work / name)
    text = _pyproject(module, tests)
    cfg = work / "pyproject.toml"
    if not cfg.exists() or cfg.read_text() != text:
        cfg.write_text(text)
    return work


def _sync(src: Path, dst: Path) -> None:
    """Mirror src onto dst, copying only changed files, times kept (mutmut re-tests what changed)."""
    if src.is_file():
        dst.parent.mkdir(parents=True, exist_ok=True)
        if not dst.exists() or dst.stat().st_mtime != src.stat().st_mtime or dst.stat().st_size != src.stat().st_size:
            shutil.copy2(src, dst)
        return
    wanted = {p.relative_to(src) for p in src.rglob("*") if "__pycache__" not in p.parts}
    if dst.exists():
        for p in sorted(dst.rglob("*"), reverse=True):
            if p.relative_to(dst) not in wanted:
                shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
    for rel in sorted(wanted):
        s, d = src / rel, dst / rel
        if s.is_dir():
            d.mkdir(parents=True, exist_ok=True)
        else:
            _sync(s, d)


def run(module: str, max_children: int) -> int:
    work = _prepare(module)
    mutmut = Path(sys.executable).with_name("mutmut")
    sys.stderr.write(f"mutmut on {module} in {work}\n")
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    return subprocess.run([str(mutmut), "run", "--max-children", str(max_children)], cwd=work, env=env).returncode


def results(module: str) -> dict | None:
    """Counts and survivors of a module from mutmut's kept results (None: never run)."""
    meta = WORK / _slug(module) / "mutants" / (module + ".meta")
    if not meta.exists():
        return None
    from mutmut.stats import status_by_exit_code

    for _ in range(20):  # mutmut rewrites the file as it goes: read a whole one
        try:
            codes = json.loads(meta.read_text())["exit_code_by_key"]
            break
        except json.JSONDecodeError:
            time.sleep(0.1)
    else:
        raise RuntimeError(f"{meta}: not a whole mutmut results file")
    status = {k: ("not run" if v is None else status_by_exit_code[v]) for k, v in codes.items()}
    survivors = sorted(k for k, s in status.items() if s not in KILLED and s != "not run")
    equivalent = [k for k in survivors if k in EQUIVALENT]
    live = [k for k in survivors if k not in EQUIVALENT]
    killed = sum(s in KILLED for s in status.values())
    not_run = sum(s == "not run" for s in status.values())
    scored = len(status) - len(equivalent) - not_run
    return {"module": module, "mutants": len(status), "killed": killed, "equivalent": len(equivalent),
            "not_run": not_run, "survived": live, "score": killed / scored if scored else None}


def _sort_key(name: str) -> tuple:
    m = re.match(r"(.*)__mutmut_(\d+)$", name)
    return (m.group(1), int(m.group(2))) if m else (name, 0)


def report() -> tuple[str, int]:
    rows, missed, lines = [], False, []
    for module in CORE:
        r = results(module)
        if r is None:
            rows.append(f"| `{module}` | not run yet | | | | | not judged |")
            missed = True
            continue
        ok = r["score"] is not None and r["score"] >= TARGET and r["not_run"] == 0
        missed |= not ok
        score = "-" if r["score"] is None else f"{100 * r['score']:.1f} %"
        verdict = "met" if ok else ("MISSED" if r["not_run"] == 0 else f"not judged: {r['not_run']} mutants not run yet")
        rows.append(f"| `{module}` | {r['mutants']} | {r['killed']} | {r['equivalent']} | {len(r['survived'])} "
                    f"| {score} | {verdict} |")
        for name in sorted(r["survived"], key=_sort_key):
            lines.append(f"- `{name}`")
    text = ("Mutation score by core module (`make mutate`; target: at least "
            f"{100 * TARGET:.0f} % killed of the mutants not accounted for as equivalent or untestable):\n\n"
            "| module | mutants | killed | accounted for (equivalent or untestable, with reasons in `benchmarks/mutate.py`) | surviving | score | target |\n"
            "|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n")
    if lines:
        text += "\nSurviving mutants (`cd out/mutate/<module> && ../../../.venv/bin/mutmut show NAME`):\n\n" + "\n".join(lines) + "\n"
    if EQUIVALENT:
        text += "\nEquivalent mutants, with the reason no test can kill them:\n\n" + "\n".join(
            f"- `{k}`: {v}" for k, v in sorted(EQUIVALENT.items(), key=lambda kv: _sort_key(kv[0]))) + "\n"
    return text, (3 if missed else 0)


def _write_readme(text: str) -> None:
    sys.path.insert(0, str(REPO / "benchmarks"))
    from targets import write_block  # benchmarks/targets.py

    write_block(REPO / "benchmarks" / "README.md", "mutate", text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("module", nargs="?", help=f"one of {', '.join(CORE)}, or 'all'")
    ap.add_argument("--max-children", type=int, default=1)
    ap.add_argument("--report", action="store_true", help="only write the report from kept results")
    ap.add_argument("--no-readme", action="store_true")
    a = ap.parse_args(argv)
    if not a.report:
        if a.module is None:
            ap.error("a module, 'all' or --report")
        modules = list(CORE) if a.module == "all" else [a.module]
        for m in modules:
            if m not in CORE:
                ap.error(f"{m}: not a core module ({', '.join(CORE)})")
            run(m, a.max_children)
    text, code = report()
    print(text)
    if not a.no_readme:
        _write_readme(text)
    return code


if __name__ == "__main__":
    sys.exit(main())
