"""Architecture rules, checked on the source (house rules in ../shared/STYLE.md).

- ``calib`` imports neither ``sim`` nor ``estimator``; ``sim`` does not import ``estimator``.
- Pure geometry modules import numpy/scipy and each other only: no files, YAML, CLI or torch.
- No ``assert`` for validation, no bare ``except:``, no ``eval``/``exec`` in the packages.
"""

import ast
from pathlib import Path

import pytest

from conftest import REPO

PACKAGES = ("calib", "sim", "estimator")
PURE_GEOMETRY = ("calib.shapes", "calib.camera", "calib.level", "calib.ranging", "calib.linefit", "calib.telephoto",
                 "calib.track_geometry", "calib.covariance",
                 "estimator.bandgeometry", "estimator.stock")
PURE_ALLOWED = {"numpy", "scipy", "__future__", "dataclasses", "math", "typing", "enum", "functools"}
FORBIDDEN = {"calib": {"sim", "estimator"}, "sim": {"estimator"}, "estimator": {"sim"}}


def modules():
    for pkg in PACKAGES:
        for path in sorted((REPO / pkg).rglob("*.py")):
            rel = path.relative_to(REPO).with_suffix("")
            name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
            yield name, path


def imported(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module)
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            raise AssertionError(f"{path}: use absolute imports")
    return out


ALL = list(modules())


def test_the_packages_exist():
    assert {n.split(".")[0] for n, _ in ALL} == set(PACKAGES)
    assert set(PURE_GEOMETRY) <= {n for n, _ in ALL}


@pytest.mark.parametrize("name, path", ALL, ids=[n for n, _ in ALL])
def test_dependency_direction(name, path):
    top = name.split(".")[0]
    bad = {m for m in imported(path) if m.split(".")[0] in FORBIDDEN[top]}
    assert not bad, f"{name} may not import {sorted(bad)}"


@pytest.mark.parametrize("name", PURE_GEOMETRY)
def test_pure_geometry_imports_numpy_scipy_only(name):
    path = dict(ALL)[name]
    bad = {m for m in imported(path) if m.split(".")[0] not in PURE_ALLOWED and m not in PURE_GEOMETRY}
    assert not bad, f"{name} is pure geometry but imports {sorted(bad)}"


@pytest.mark.parametrize("name, path", ALL, ids=[n for n, _ in ALL])
def test_no_assert_bare_except_or_eval(name, path):
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        assert not isinstance(node, ast.Assert), f"{name}:{node.lineno}: assert used for validation"
        if isinstance(node, ast.ExceptHandler):
            assert node.type is not None, f"{name}:{node.lineno}: bare except"
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            assert node.func.id not in ("eval", "exec"), f"{name}:{node.lineno}: {node.func.id}"


def test_the_rule_checker_can_fail(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import sim.render\nfrom estimator import x\n")
    assert imported(bad) == {"sim.render", "estimator"}


#: Data flows one way: frames -> segmentation -> band geometry -> ranges -> tracks -> trains -> zone decisions. A
#: stage's modules import none of a later stage's (the CLIs, the runner and train_setup, which wire them, stand
#: after all).
LATER_STAGES = {"estimator.tracking": ("estimator.trains", "estimator.zones"),
                "estimator.trains": ("estimator.zones", "estimator.runner", "estimator.cli", "estimator.train_setup"),
                "estimator.zones": ("estimator.runner", "estimator.cli", "estimator.train_setup")}
EARLIER = ("estimator.conditions", "estimator.segment", "estimator.learned", "estimator.yolov8", "estimator.edges",
           "estimator.corners", "estimator.bandgeometry", "estimator.stock", "estimator.pipeline",
           "estimator.plausibility")


@pytest.mark.parametrize("name", list(LATER_STAGES) + list(EARLIER))
def test_no_stage_imports_a_later_one(name):
    later = set(LATER_STAGES[name]) if name in LATER_STAGES else {"estimator.tracking", "estimator.trains",
                                                                   "estimator.zones", "estimator.runner"}
    bad = imported(dict(ALL)[name]) & later
    assert not bad, f"{name} imports the later stage(s) {sorted(bad)}"
