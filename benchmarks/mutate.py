"""Mutation testing of the core modules with mutmut, one module at a time.

    .venv/bin/python benchmarks/mutate.py MODULE [--max-children 1]   # e.g. calib/camera.py
    .venv/bin/python benchmarks/mutate.py all
    .venv/bin/python benchmarks/mutate.py --report                   # README block from kept results
    .venv/bin/python benchmarks/mutate.py MODULE --recheck [--also TEST_ID...]  # survivors against new tests

``make mutate MODULE=calib/camera.py`` runs it (``make mutate`` runs every core module).
Each module has a work folder of its own under ``out/mutate/<module>/`` (git-ignored):
a copy of the packages and tests (mirrored with their times, so mutmut re-tests only the
functions that changed), a ``pyproject.toml`` that tells mutmut to mutate that one
module and to select among that module's test files, and mutmut's own ``mutants/``
folder, which holds its results between runs. A stopped run continues where it left off.

Every module is run against the test files that exercise it (``CORE``): mutmut then
runs, for each mutant, only the tests that call the mutated function. The score is
killed / (mutants - equivalent): a survivor that no test can kill because the program's
output does not depend on it is listed in benchmarks/mutants_equivalent.py with its
reason (by its mutated line, so that it survives renumbering), and each other survivor
is a test to write. The score and the survivors go to the ``mutate`` block of
benchmarks/README.md. Target (issue 16): at least 85 % in each core module.
Exit code 0 when every module run (or, with ``--report``, every core module) meets it,
3 when one does not or has mutants not yet run, 1 when mutmut itself stopped.
"""

from __future__ import annotations

import argparse
import difflib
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
    "estimator/bandgeometry.py": ("tests/test_estimator_geometry.py", "tests/test_covariance.py"),
    "calib/pitch.py": ("tests/test_pitch.py",),
    "calib/intrinsics.py": ("tests/test_intrinsics.py", "tests/test_intrinsics_checks.py", "tests/test_covariance.py"),
    "calib/saddle.py": ("tests/test_corners.py",),
    "calib/aprilgrid.py": ("tests/test_corners.py",),
    "calib/covariance.py": ("tests/test_covariance.py", "tests/test_pitch.py"),
    "calib/config/schema.py": ("tests/test_schema.py", "tests/test_broken_configs.py", "tests/test_strict_yaml.py",
                               "tests/test_lines.py"),
    "calib/track_geometry.py": ("tests/test_lines.py", "tests/test_plausibility.py", "tests/test_tracking.py",
                                "tests/test_zones.py"),
    "estimator/tracking.py": ("tests/test_tracking.py",),
    "estimator/trains.py": ("tests/test_trains.py",),
    "estimator/records.py": ("tests/test_records.py",),
    "estimator/zones.py": ("tests/test_zones.py",),
    "estimator/evaluate.py": ("tests/test_scoring.py", "tests/test_eval_labels.py", "tests/test_tracking.py",
                              "tests/test_zones.py"),
    "estimator/odometry.py": ("tests/test_odometry.py",),
    "estimator/conditions.py": ("tests/test_conditions.py",),
    "estimator/plausibility.py": ("tests/test_plausibility.py", "tests/test_tracking.py"),
    "calib/config/fields.py": ("tests/test_fields.py", "tests/test_fields_loading.py", "tests/test_schema.py",
                               "tests/test_broken_configs.py", "tests/test_strict_yaml.py"),
    "estimator/yolov8.py": ("tests/test_yolov8.py",),
    "calib/config/atomic.py": ("tests/test_atomic.py", "tests/test_fleet_locks.py", "tests/test_fleet_cli.py"),
    "calib/config/roundtrip.py": ("tests/test_fleet_cli.py", "tests/test_roundtrip.py"),
    "calib/config/strict_yaml.py": ("tests/test_strict_yaml.py",),
    "calib/captures.py": ("tests/test_captures.py",),
    "calib/config/files.py": ("tests/test_config_files.py", "tests/test_fields_loading.py", "tests/test_fleet_cli.py",
                              "tests/test_broken_configs.py", "tests/test_roundtrip.py", "tests/test_atomic.py",
                              "tests/test_schema.py", "tests/test_lines.py", "tests/test_fields.py"),
    "calib/config/fleet.py": ("tests/test_fleet_cli.py", "tests/test_fields_loading.py", "tests/test_broken_configs.py",
                              "tests/test_schema.py", "tests/test_lines.py", "tests/test_config_files.py"),
    "calib/fleet_cli.py": ("tests/test_fleet_cli.py", "tests/test_broken_configs.py", "tests/test_fields_loading.py"),
}

# mutmut's options for a module, beside the defaults: onnxruntime's threads do not survive
# mutmut's fork of a warmed-up worker (every mutant timed out), so the decoder's mutants run
# each in a fresh process
# (slower: a fresh process imports torch and onnxruntime, seconds of CPU that mutmut's timeout,
# scaled from the tests' own time, must allow for)
OPTIONS: dict[str, str] = {"estimator/yolov8.py": 'process_isolation = "spawn"\ntimeout_constant = 60.0\n',
                           # the lock's tests start and reap processes of their own, which mutmut's forked
                           # workers mistake for theirs (it stopped with a KeyError on a pid)
                           "calib/config/atomic.py": 'process_isolation = "spawn"\ntimeout_constant = 60.0\n'}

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
        # a mutant that loops (a solver's residuals mutated) is stopped at 4x its tests' own time, not 15x
        "timeout_multiplier = 4.0\n"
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


def _results_behind(work: Path, module: str) -> bool:
    """Whether mutmut's mutated copy of ``module`` has no results file, or one older than itself."""
    mutated = work / "mutants" / module
    meta = mutated.with_name(mutated.name + ".meta")
    return mutated.exists() and (not meta.exists() or meta.stat().st_mtime < mutated.stat().st_mtime)


def run(module: str, max_children: int) -> int:
    work = _prepare(module)
    mutmut = Path(sys.executable).with_name("mutmut")
    if _results_behind(work, module):
        # a run stopped between writing the mutants and their results file: mutmut would take the
        # module as generated and run none of its mutants (or keep the old code's verdicts), so start
        # that module's work over
        sys.stderr.write(f"{work / 'mutants' / module}: mutants newer than their results (a stopped run): "
                         "generating them again\n")
        shutil.rmtree(work / "mutants")
    stats = work / "mutants" / "mutmut-stats.json"
    if stats.exists() and (REPO / module).stat().st_mtime > stats.stat().st_mtime:
        # the module changed since mutmut recorded which tests call which of its functions: with its test files
        # unchanged mutmut keeps that record, and a function new since (or now reached through another) would be
        # tested by the tests recorded for it alone (a new method that an old one now calls: none of the old
        # one's tests); have it recorded again (one pass of the module's tests)
        stats.unlink()
    sys.stderr.write(f"mutmut on {module} in {work}\n")
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    return subprocess.run([str(mutmut), "run", "--max-children", str(max_children)], cwd=work, env=env).returncode


def recheck(module: str, timeout_s: float = 600.0, also: tuple[str, ...] = ()) -> int:
    """Re-test a module's surviving mutants against today's tests, without a whole new run.

    mutmut re-tests a module's mutants when its tests change; after a change that only adds
    tests, this runs each survivor (``MUTANT_UNDER_TEST``, as mutmut does) against the tests added
    since mutmut last collected the module's tests (its ``mutmut-stats.json``: the others ran on
    every survivor already), and records the ones they kill. A test changed in place is not among
    them: name it in ``also`` (test ids), or run the module again. Returns how many it killed.
    """
    work = _prepare(module)
    mutants = work / "mutants"
    _sync(REPO / "tests", mutants / "tests")
    r = results(module)
    if r is None:
        return 0
    meta = mutants / (module + ".meta")
    tests = [t for t in CORE[module] if (REPO / t).exists()]
    clean = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *tests], cwd=mutants,
                           env=dict(os.environ, MUTANT_UNDER_TEST="", PYTHONDONTWRITEBYTECODE="1"),
                           capture_output=True, text=True)
    if clean.returncode != 0:  # the mutated copy is of older code than today's tests test: a whole run is needed
        raise SystemExit(f"{module}: today's tests fail on the code mutmut mutated (it changed since): "
                         f"run `make mutate MODULE={module}` instead\n{clean.stdout[-2000:]}")
    added = _new_tests(mutants, tests)  # one pytest collection
    new = added + [t for t in also if t not in added]
    sys.stderr.write(f"{module}: {len(new)} tests added since the last run\n")
    killed = []
    for name in r["survived"] if new else []:
        env = dict(os.environ, MUTANT_UNDER_TEST=name, PYTHONDONTWRITEBYTECODE="1")
        try:
            rc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *new],
                                cwd=mutants, env=env, capture_output=True, timeout=timeout_s).returncode
        except subprocess.TimeoutExpired:
            rc = 36  # mutmut's "timeout", which counts as killed
        if rc not in (0, 5):
            killed.append((name, 1 if rc != 36 else 36))
        sys.stderr.write(f"{name}: {'killed' if rc not in (0, 5) else 'survives'}\n")
    if killed:
        data = json.loads(meta.read_text())
        for name, code in killed:
            data["exit_code_by_key"][name] = code
        tmp = meta.with_name(meta.name + ".tmp")
        tmp.write_text(json.dumps(data))
        os.replace(tmp, meta)
    return len(killed)


def _new_tests(mutants: Path, tests: list[str]) -> list[str]:
    """Test ids of ``tests`` (files) that mutmut's last stats collection did not know."""
    known = set(json.loads((mutants / "mutmut-stats.json").read_text()).get("duration_by_test", {}))
    listed = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider", *tests],
                            cwd=mutants, env=dict(os.environ, MUTANT_UNDER_TEST="", PYTHONDONTWRITEBYTECODE="1"),
                            capture_output=True, text=True).stdout
    return [t for t in listed.splitlines() if "::" in t and t not in known]


def _function_bodies(mutants_py: str) -> dict[str, list[str]]:
    """Each function of mutmut's mutated module (``x_f__mutmut_orig``, ``x_f__mutmut_3``, ...): its stripped lines."""
    bodies, name, ind = {}, None, ""
    for line in mutants_py.splitlines():
        m = re.match(r"([ \t]*)def (x\S*?__mutmut_\w+)\(", line)
        if m:
            name, ind = m.group(2), m.group(1)
            bodies[name] = [line.strip().replace(name, "FN", 1)]
        elif name is not None:
            if line.strip() and not line.startswith(ind + " ") and not line.startswith(ind + "\t"):
                name = None
            elif line.strip():
                bodies[name].append(line.strip())
    return bodies


def _mutated_line(bodies: dict, mutant: str) -> str | None:
    """The one line a mutant (``<module>.x_f__mutmut_3``) changes, as mutmut writes it (None: none or several)."""
    name = mutant[mutant.index(".x") + 1:] if ".x" in mutant else mutant
    orig = bodies.get(name.rsplit("__mutmut_", 1)[0] + "__mutmut_orig")
    mut = bodies.get(name)
    if orig is None or mut is None:
        return None
    added = [ln for ln in difflib.ndiff(orig, mut) if ln.startswith("+ ")]
    return added[0][2:] if len(added) == 1 else None


def results(module: str) -> dict | None:
    """Counts, survivors and stale accounted-for entries of a module from mutmut's kept results (None: never run)."""
    from mutmut.stats import status_by_exit_code

    from mutants_equivalent import EQUIVALENT  # benchmarks/mutants_equivalent.py

    mutants = WORK / _slug(module) / "mutants" / module
    meta = mutants.with_name(mutants.name + ".meta")
    if not meta.exists():
        return None
    for _ in range(20):  # mutmut rewrites the file as it goes: read a whole one
        try:
            codes = json.loads(meta.read_text())["exit_code_by_key"]
            break
        except json.JSONDecodeError:
            time.sleep(0.1)
    else:
        raise RuntimeError(f"{meta}: not a whole mutmut results file")
    bodies = _function_bodies(mutants.read_text())
    status = {k: ("not run" if v is None else status_by_exit_code[v]) for k, v in codes.items()}
    survivors = sorted(k for k, s in status.items() if s not in KILLED and s != "not run")
    prefix = _slug(module) + "."
    line_of = {k: (k.rsplit("__mutmut_", 1)[0], _mutated_line(bodies, k)) for k in codes}  # (function, line)
    accounted = [k for k in survivors if line_of[k][1] is not None and line_of[k][1] in EQUIVALENT.get(line_of[k][0], {})]
    accounted_set = set(accounted)
    live = [k for k in survivors if k not in accounted_set]
    mutated = set(line_of.values())
    stale = [f"{fn}: {line}" for fn, lines in EQUIVALENT.items() if fn.startswith(prefix)
             for line in lines if (fn, line) not in mutated]
    killed = sum(s in KILLED for s in status.values())
    not_run = sum(s == "not run" for s in status.values())
    scored = len(status) - len(accounted) - not_run
    return {"module": module, "mutants": len(status), "killed": killed, "equivalent": len(accounted),
            "not_run": not_run, "survived": live, "stale": stale, "score": killed / scored if scored else None}


def _sort_key(name: str) -> tuple:
    m = re.match(r"(.*)__mutmut_(\d+)$", name)
    return (m.group(1), int(m.group(2))) if m else (name, 0)


def report(judged: list[str]) -> tuple[str, int]:
    """The README block for every core module, and the exit code for the modules in ``judged``."""
    rows, missed, lines, stale = [], False, [], []
    for module in CORE:
        r = results(module)
        if r is None:
            rows.append(f"| `{module}` | not run yet | | | | | not judged |")
            missed |= module in judged
            continue
        scored = r["score"] is not None and r["score"] >= TARGET
        ok = scored and r["not_run"] == 0 and not r["survived"]
        missed |= module in judged and not ok
        score = "-" if r["score"] is None else f"{100 * r['score']:.1f} %"
        if r["not_run"]:
            verdict = f"not judged: {r['not_run']} mutants not run yet"
        elif ok:
            verdict = "met"
        elif scored:
            verdict = f"MISSED: score met, {len(r['survived'])} survivors neither killed nor accounted for"
        else:
            verdict = "MISSED"
        rows.append(f"| `{module}` | {r['mutants']} | {r['killed']} | {r['equivalent']} | {len(r['survived'])} "
                    f"| {score} | {verdict} |")
        lines += [f"- `{name}`" for name in sorted(r["survived"], key=_sort_key)]
        stale += [f"- {e}" for e in r["stale"]]
    text = ("Mutation score by core module (`make mutate`; target: at least "
            f"{100 * TARGET:.0f} % killed of the mutants not accounted for as equivalent, and every other "
            "survivor killed by a test or accounted for):\n\n"
            "| module | mutants | killed | equivalent (with reasons in `benchmarks/mutants_equivalent.py`) "
            "| surviving | score | target |\n"
            "|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n")
    if lines:
        text += ("\nSurviving mutants, each a test to write (`cd out/mutate/<module> && ../../../.venv/bin/mutmut "
                 "show NAME`):\n\n" + "\n".join(lines) + "\n")
    if stale:
        text += ("\nEntries of `benchmarks/mutants_equivalent.py` that match no mutant of the last run (the code "
                 "changed, or a module was not run since): check and remove them\n\n" + "\n".join(stale) + "\n")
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
    ap.add_argument("--recheck", action="store_true",
                    help="re-test the module's surviving mutants against the tests added since its run (no new run)")
    ap.add_argument("--also", nargs="+", default=(), metavar="TEST_ID",
                    help="with --recheck: tests changed in place to run as well (tests/test_x.py::test_y)")
    a = ap.parse_args(argv)
    if not a.report and a.module is None:
        ap.error("a module, 'all' or --report")
    modules = list(CORE) if a.report or a.module == "all" else [a.module]
    for m in modules:
        if m not in CORE:
            ap.error(f"{m}: not a core module ({', '.join(CORE)})")
    if a.recheck:
        for m in modules:
            sys.stderr.write(f"{m}: {recheck(m, also=tuple(a.also))} surviving mutants killed by today's tests\n")
    elif not a.report:
        for m in modules:
            rc = run(m, a.max_children)
            if rc != 0:
                sys.stderr.write(f"mutmut stopped on {m} with exit code {rc} (its output above says why)\n")
                return 1
    text, code = report(modules)
    print(text)
    if not a.no_readme:
        _write_readme(text)
    return code


if __name__ == "__main__":
    sys.exit(main())
