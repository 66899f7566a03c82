"""A lint over the test suite: no assertion that cannot fail.

Rules (each found once in this suite, issue 16):
- an assert of a constant (``assert True``, ``assert 1``);
- an assert whose value is a conditional with a constant branch
  (``assert a == b if cond else True``: for the other cases it asserts nothing);
- an assert of an ``or`` with a constant true operand (``assert x or True``);
- ``cv2.pointPolygonTest(..., False) >= -1``: that call returns -1, 0 or +1, so it always holds;
- a share or fraction bounded above by 1 only (``0.8 < share <= 1.0``), which no sigma too large
  can fail: bound it by what honest values would give.
"""

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parent


def _const_true(node) -> bool:
    return isinstance(node, ast.Constant) and bool(node.value)


def _problems(tree: ast.AST) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Assert):
            continue
        t = node.test
        if isinstance(t, ast.Constant):
            out.append((node.lineno, "asserts a constant"))
        if isinstance(t, ast.IfExp) and (isinstance(t.body, ast.Constant) or isinstance(t.orelse, ast.Constant)):
            out.append((node.lineno, "a conditional with a constant branch asserts nothing on that branch"))
        if isinstance(t, ast.BoolOp) and isinstance(t.op, ast.Or) and any(_const_true(v) for v in t.values):
            out.append((node.lineno, "'or' with a constant true operand"))
        for cmp in (n for n in ast.walk(t) if isinstance(n, ast.Compare)):
            left = cmp.left
            if (isinstance(left, ast.Call) and getattr(left.func, "attr", getattr(left.func, "id", "")) == "pointPolygonTest"
                    and len(left.args) == 3 and isinstance(left.args[2], ast.Constant) and left.args[2].value is False
                    and isinstance(cmp.ops[0], ast.GtE) and isinstance(cmp.comparators[0], ast.UnaryOp)):
                out.append((node.lineno, "pointPolygonTest(..., False) >= -1 always holds"))
            if (len(cmp.ops) == 2 and isinstance(cmp.ops[1], ast.LtE) and isinstance(cmp.comparators[1], ast.Constant)
                    and cmp.comparators[1].value == 1.0):
                out.append((node.lineno, "a share bounded above by 1 only: bound it by what honest values give"))
    return out


def test_the_lint_finds_each_vacuous_form():
    src = "\n".join([
        "assert True",
        "assert a == b if c else True",
        "assert x or True",
        "assert cv2.pointPolygonTest(p, q, False) >= -1",
        "assert 0.8 < share <= 1.0",
        "assert a == b",
        "assert lo <= share <= hi",
        "assert cv2.pointPolygonTest(p, q, True) >= -1.0",
    ])
    assert [line for line, _ in _problems(ast.parse(src))] == [1, 2, 3, 4, 5]


def test_no_test_asserts_something_that_cannot_fail():
    found = []
    for path in sorted(TESTS.glob("test_*.py")):
        if path.name == Path(__file__).name:
            continue
        for line, why in _problems(ast.parse(path.read_text(), str(path))):
            found.append(f"{path.name}:{line}: {why}")
    assert not found, "\n".join(found)
