"""benchmarks/mutate.py: how mutmut's kept results become the score, the survivors and the verdict.

A small mutated module and its results file are written here by hand, in mutmut's layout
(``out/mutate/<module>/mutants/<module>`` and its ``.meta``), so every count is known.
"""

import json
import sys
from pathlib import Path

import pytest

pytest.importorskip("mutmut")  # the dev extra: `make setup` installs it
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import mutate  # noqa: E402

MUTATED = '''\
def x_f__mutmut_orig(a, b):
    c = a + b
    return c * 2
def x_f__mutmut_1(a, b):
    c = a - b
    return c * 2
def x_f__mutmut_2(a, b):
    c = a + b
    return c * 3
def x_f__mutmut_3(a, b):
    c = a + b
    return c / 2
def x_f__mutmut_4(a, b):
    c = a + b
    return c ** 2
def x_f__mutmut_5(a, b):
    c = None
    return None
'''


def test_each_mutant_is_named_by_the_one_line_it_changes():
    bodies = mutate._function_bodies(MUTATED)
    assert bodies["x_f__mutmut_orig"] == ["def FN(a, b):", "c = a + b", "return c * 2"]
    assert mutate._mutated_line(bodies, "pkg.mod.x_f__mutmut_1") == "c = a - b"
    assert mutate._mutated_line(bodies, "pkg.mod.x_f__mutmut_3") == "return c / 2"
    assert mutate._mutated_line(bodies, "pkg.mod.x_f__mutmut_5") is None  # two lines changed: no one line
    assert mutate._mutated_line(bodies, "pkg.mod.x_g__mutmut_1") is None  # no such function


def test_results_count_killed_accounted_and_surviving(tmp_path, monkeypatch):
    """Exit codes as mutmut records them: 1 killed, 0 survived, 36 timeout (killed), 33 no tests
    (a survivor: no test ran it), None not run yet. Mutant 2 is accounted for by its line; an entry
    whose line no mutant has any more is stale."""
    import mutants_equivalent

    work = tmp_path / "pkg.mod" / "mutants" / "pkg" / "mod.py"
    work.parent.mkdir(parents=True)
    work.write_text(MUTATED)
    codes = {"pkg.mod.x_f__mutmut_1": 1, "pkg.mod.x_f__mutmut_2": 0, "pkg.mod.x_f__mutmut_3": 36,
             "pkg.mod.x_f__mutmut_4": 33, "pkg.mod.x_f__mutmut_5": 0}
    work.with_name("mod.py.meta").write_text(json.dumps({"exit_code_by_key": codes}))
    monkeypatch.setattr(mutate, "WORK", tmp_path)
    monkeypatch.setattr(mutants_equivalent, "EQUIVALENT", {"pkg.mod.x_f": {"return c * 3": "why", "return c + 2": "gone"}})
    r = mutate.results("pkg/mod.py")
    assert r["mutants"] == 5 and r["killed"] == 2 and r["equivalent"] == 1 and r["not_run"] == 0
    assert r["survived"] == ["pkg.mod.x_f__mutmut_4", "pkg.mod.x_f__mutmut_5"]
    assert r["stale"] == ["pkg.mod.x_f: return c + 2"]
    assert r["score"] == pytest.approx(2 / 4)

    codes["pkg.mod.x_f__mutmut_5"] = None
    work.with_name("mod.py.meta").write_text(json.dumps({"exit_code_by_key": codes}))
    r = mutate.results("pkg/mod.py")
    assert r["not_run"] == 1 and r["survived"] == ["pkg.mod.x_f__mutmut_4"] and r["score"] == pytest.approx(2 / 3)
    assert mutate.results("pkg/other.py") is None


def test_a_module_is_met_only_at_the_score_with_no_survivor_left(monkeypatch):
    runs = {"a.py": {"module": "a.py", "mutants": 100, "killed": 90, "equivalent": 10, "not_run": 0, "survived": [],
                     "stale": [], "score": 1.0},
            "b.py": {"module": "b.py", "mutants": 100, "killed": 90, "equivalent": 0, "not_run": 0,
                     "survived": [f"b.x_f__mutmut_{i}" for i in (10, 9, 2)], "stale": [], "score": 0.9},
            "c.py": {"module": "c.py", "mutants": 100, "killed": 80, "equivalent": 0, "not_run": 0,
                     "survived": ["c.x_g__mutmut_1"], "stale": [], "score": 0.8},
            "d.py": None}
    monkeypatch.setattr(mutate, "CORE", dict.fromkeys(runs, ()))
    monkeypatch.setattr(mutate, "results", runs.get)
    text, code = mutate.report(["a.py"])
    assert code == 0
    assert "| `a.py` | 100 | 90 | 10 | 0 | 100.0 % | met |" in text
    assert "| `b.py` | 100 | 90 | 0 | 3 | 90.0 % | MISSED: score met, 3 survivors neither killed nor accounted for |" in text
    assert "| `c.py` | 100 | 80 | 0 | 1 | 80.0 % | MISSED |" in text
    assert "| `d.py` | not run yet | | | | | not judged |" in text
    assert text.index("b.x_f__mutmut_2`") < text.index("b.x_f__mutmut_9`") < text.index("b.x_f__mutmut_10`")
    for judged in (["b.py"], ["c.py"], ["d.py"], ["a.py", "b.py"]):
        assert mutate.report(judged)[1] == 3, judged


def test_mutants_without_results_or_newer_than_them_are_generated_again(tmp_path):
    import os

    work = tmp_path / "pkg.mod"
    assert mutate._results_behind(work, "pkg/mod.py") is False  # never run
    mutated = work / "mutants" / "pkg" / "mod.py"
    mutated.parent.mkdir(parents=True)
    mutated.write_text(MUTATED)
    assert mutate._results_behind(work, "pkg/mod.py") is True  # stopped before its results were written
    meta = mutated.with_name("mod.py.meta")
    meta.write_text("{}")
    os.utime(mutated, (1000, 1000))
    os.utime(meta, (2000, 2000))
    assert mutate._results_behind(work, "pkg/mod.py") is False
    os.utime(mutated, (3000, 3000))  # regenerated for changed code, stopped before the results caught up
    assert mutate._results_behind(work, "pkg/mod.py") is True
