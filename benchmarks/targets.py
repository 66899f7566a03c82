"""Benchmark targets that judge themselves, and the README blocks their outputs fill.

A benchmark builds one :class:`Target` per figure it is held to (the figure it
measured, the comparison and value(s) from the issue that set the target, and
that issue), then :func:`finish` prints its results and the side-by-side table
``figure | target | met / MISSED``, writes both into its own block of
``benchmarks/README.md`` (:func:`write_block`) and returns the exit code the
script exits with:

- ``0``: every target met;
- ``3``: at least one target missed, or a figure could not be measured. This is
  the product's "a check that ran and failed" (README, Commands); it does not
  clash with a crashed script (Python exits 1) or bad arguments (argparse
  exits 2), so ``make bench`` stops on any of them and the code says which.

A figure that is ``None`` or NaN was not measured: it counts as missed, so a
benchmark that silently skipped a part cannot pass.

Pure apart from :func:`write_block`'s one file and :func:`finish`'s printing.
"""

from __future__ import annotations

import contextlib
import datetime
import math
import os
import re
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, TextIO

__all__ = ["Target", "MISSED_EXIT_CODE", "README", "evaluate", "targets_markdown", "write_block", "add_readme_flag",
           "finish"]

#: Exit code of a benchmark with a missed target ("a check that ran and failed").
MISSED_EXIT_CODE = 3

#: The README the benchmarks write their blocks into.
README = Path(__file__).resolve().parent / "README.md"

_OPS = ("<=", "<", ">=", ">", "==", "in")
_BLOCK_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


@dataclass(frozen=True)
class Target:
    """One figure against its target.

    ``op`` is one of ``<=``, ``<``, ``>=``, ``>``, ``==`` (``value`` a number) or
    ``in`` (``value`` a pair ``(lo, hi)``, both ends included). ``unit`` is
    printed after the numbers; ``source`` names where the target comes from
    ("issue 5"); ``fmt`` formats figure and value (a ``format`` spec).
    ``figure`` ``None`` or NaN: not measured, which is not met.
    """

    name: str
    figure: float | None
    op: str
    value: float | tuple[float, float]
    unit: str = ""
    source: str = ""
    fmt: str = ".3f"

    def __post_init__(self) -> None:
        if self.op not in _OPS:
            raise ValueError(f"op: must be one of {', '.join(_OPS)}, got {self.op!r}")
        if self.op == "in":
            if not (isinstance(self.value, (tuple, list)) and len(self.value) == 2):
                raise ValueError(f"value: 'in' needs a pair (lo, hi), got {self.value!r}")
            if self.value[0] > self.value[1]:
                raise ValueError(f"value: lo must not exceed hi, got {self.value!r}")
        elif isinstance(self.value, (tuple, list)):
            raise ValueError(f"value: {self.op!r} needs one number, got {self.value!r}")

    @property
    def measured(self) -> bool:
        return self.figure is not None and not math.isnan(float(self.figure))

    @property
    def met(self) -> bool:
        if not self.measured:
            return False
        x = float(self.figure)
        if self.op == "in":
            lo, hi = self.value
            return lo <= x <= hi
        v = float(self.value)
        return {"<=": x <= v, "<": x < v, ">=": x >= v, ">": x > v, "==": x == v}[self.op]

    def _num(self, x: float) -> str:
        x = int(round(x)) if self.fmt.endswith("d") else x
        return format(x, self.fmt) + (f" {self.unit}" if self.unit else "")

    @property
    def figure_text(self) -> str:
        return self._num(float(self.figure)) if self.measured else "not measured"

    @property
    def target_text(self) -> str:
        if self.op == "in":
            lo, hi = self.value
            return f"in [{self._num(lo)}, {self._num(hi)}]"
        return f"{self.op} {self._num(float(self.value))}"

    def as_dict(self) -> dict:
        """Plain data for a benchmark's ``--json`` output."""
        value = list(self.value) if self.op == "in" else self.value
        return {"name": self.name, "figure": self.figure if self.measured else None, "op": self.op, "value": value,
                "unit": self.unit, "source": self.source, "met": self.met}

    @property
    def verdict(self) -> str:
        return "met" if self.met else ("MISSED (not measured)" if not self.measured else "MISSED")


def targets_markdown(targets: Iterable[Target]) -> str:
    """The side-by-side table, Markdown: ``| target | figure | target | verdict | from |``, one row each."""
    rows = ["| target | figure | target | verdict | from |", "|---|---|---|---|---|"]
    for t in targets:
        verdict = "met" if t.met else f"**{t.verdict}**"
        rows.append(f"| {t.name} | {t.figure_text} | {t.target_text} | {verdict} | {t.source} |")
    return "\n".join(rows)


def evaluate(targets: Iterable[Target], out: TextIO | None = None) -> int:
    """Print the side-by-side table of ``targets`` and a count line to ``out`` (stdout); return the exit code.

    0 when every target is met, :data:`MISSED_EXIT_CODE` (3) when any is missed
    or not measured, and also when ``targets`` is empty (a benchmark with
    nothing to judge has lost its targets).
    """
    targets = list(targets)
    out = sys.stdout if out is None else out
    missed = [t for t in targets if not t.met]
    print(targets_markdown(targets), file=out)
    if not targets:
        print("\nno targets: nothing was judged", file=out)
        return MISSED_EXIT_CODE
    print(f"\ntargets: {len(targets) - len(missed)} of {len(targets)} met"
          + (f"; MISSED: {', '.join(t.name for t in missed)}" if missed else ""), file=out, flush=True)
    return MISSED_EXIT_CODE if missed else 0


def write_block(readme_path: str | os.PathLike, name: str, markdown_text: str) -> None:
    """Replace the text between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->`` in ``readme_path``.

    ``name``: letters, digits, ``_``, ``-`` and ``.`` (e.g. ``bench_calib``,
    ``mutate``). ``markdown_text`` goes between the two marker lines, with one
    newline after the begin marker and one before the end marker; everything
    outside the markers is kept byte for byte. Where the markers are absent
    they are added, with the text, at the end of the file (a blank line
    before them); a missing file is created. A marker present twice, or a
    begin without its end (or the reverse, or in the wrong order), raises
    ``ValueError`` and leaves the file alone. Written atomically: a temporary
    file in the same folder, then ``os.replace``.
    """
    if not _BLOCK_NAME.match(name):
        raise ValueError(f"name: letters, digits, '_', '-' or '.' only, got {name!r}")
    path = Path(readme_path)
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    text = ""
    if path.exists():
        with open(path, encoding="utf-8", newline="") as f:
            text = f.read()
    body = "\n" + markdown_text.strip("\n") + "\n"
    nb, ne = text.count(begin), text.count(end)
    if nb == 0 and ne == 0:
        sep = "" if not text else ("\n" if text.endswith("\n") else "\n\n")
        new = text + sep + begin + body + end + "\n"
    elif nb == 1 and ne == 1 and text.index(begin) < text.index(end):
        i, j = text.index(begin) + len(begin), text.index(end)
        new = text[:i] + body + text[j:]
    else:
        raise ValueError(f"{path}: markers of block {name!r} found {nb} begin and {ne} end times "
                         "(need one each, begin first, or none)")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(new)
        if path.exists():
            os.chmod(tmp, path.stat().st_mode & 0o777)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def add_readme_flag(parser) -> None:
    """``--no-readme``: judge and print, but leave ``benchmarks/README.md`` alone (default: write the block)."""
    parser.add_argument("--no-readme", action="store_true",
                        help="do not write this benchmark's block of benchmarks/README.md")


def finish(name: str, results_markdown: str, targets: list[Target], *, readme: bool = True,
           note: str = "", out: TextIO | None = None, readme_path: str | os.PathLike = README) -> int:
    """A benchmark's last step: print the targets table, write the README block, return the exit code.

    ``results_markdown``: the benchmark's results as it printed them (tables
    and lines); ``note``: a line on what was run (sizes, flags), put at the
    top of the block with the date, the script's command line and the
    machine's load average. The block
    ``name`` (the script's name) holds the note, the results and the targets
    table; ``readme=False`` (``--no-readme``) writes nothing.
    """
    out = sys.stdout if out is None else out
    print(file=out)
    code = evaluate(targets, out)
    if readme:
        cmd = " ".join(["benchmarks/" + Path(sys.argv[0]).name, *sys.argv[1:]]) if sys.argv and sys.argv[0] else name
        head = f"Written by `{cmd}` on {datetime.date.today().isoformat()} (exit code {code})"
        head += f": {note}" if note else ""
        if hasattr(os, "getloadavg"):  # how busy the shared machine was: speed figures read low beside other work
            head += (f"; load average at the end {', '.join(f'{x:.1f}' for x in os.getloadavg())} (1, 5, 15 min) "
                     f"on {os.cpu_count()} cores")
        head += "."
        verdict = ("every target met" if code == 0 else
                   f"**{sum(not t.met for t in targets)} of {len(targets)} targets missed**" if targets else "**no targets**")
        block = f"{head}\n\n{results_markdown.strip()}\n\nTargets ({verdict}):\n\n{targets_markdown(targets)}"
        write_block(readme_path, name, block)
        print(f"wrote block {name!r} of {readme_path}", file=sys.stderr)
    return code
