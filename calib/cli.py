"""`calib`: commissioning a train's camera. Thin: parses, calls ``calib``, formats.

Today: ``calib make-target`` (printable boards). ``intrinsics``, ``detect``,
``check-pitch`` and ``check-telephoto`` follow (issue 4).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from calib.cli_support import InputError, emit_json, reporting, require_range, run_app, say
from calib.config.files import load_target
from calib.print_target import render_printable, save_printable

app = typer.Typer(no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False,
                  help="Commission a train's camera: targets, intrinsics, pitch, telephoto check.")



@app.callback()
def _group() -> None:
    """Commission a train's camera: targets, intrinsics, pitch, telephoto check."""


JsonOpt = Annotated[bool, typer.Option("--json", help="print exactly one JSON object on stdout")]


@app.command("make-target")
def make_target(
    target: Annotated[Path, typer.Argument(help="target YAML (Kalibr format, or charuco)")],
    out: Annotated[Path, typer.Option("--out", help="output file: .png or .pdf")],
    dpi: Annotated[float, typer.Option(help="printer resolution, dots per inch")] = 300.0,
    margin_mm: Annotated[float, typer.Option(help="white margin around the pattern")] = 20.0,
    json_: JsonOpt = False,
):
    """A printable board at true scale, with a caption in the margin."""
    with reporting(json_):
        t = load_target(target).model
        if out.suffix.lower() not in (".png", ".pdf"):
            raise InputError(f"{out}: --out must end in .png or .pdf")
        require_range("--dpi", dpi, 50, 2400)
        require_range("--margin-mm", margin_mm, 0, 500)
        printable = render_printable(t, dpi, margin_mm / 1000.0, caption=target.stem)
        save_printable(printable, out)
    info = {"ok": True, "file": str(out), "target_type": t.target_type, "dpi": dpi,
            "size_mm": [round(x * 1000, 2) for x in printable.size_m], "pixels": list(printable.image.shape[::-1]),
            "max_edge_rounding_mm": round(printable.max_rounding_m * 1000, 4)}
    if json_:
        emit_json(info)
    else:
        say(f"wrote {out}: {info['size_mm'][0]} x {info['size_mm'][1]} mm at {dpi:g} dpi "
            f"(print at 100 %, no scaling; edges within {info['max_edge_rounding_mm']} mm)")


def main() -> None:
    sys.exit(run_app(app, "calib"))
