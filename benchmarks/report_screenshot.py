"""Check a browser's screenshot of a commissioning report: every picture of the page is in it.

    .venv/bin/python benchmarks/report_screenshot.py SCREENSHOT.png REPORT_DIR [--json]

``make report-check`` renders a session, writes the report (``calib intrinsics --report``,
``calib check-pitch --report``), has headless Chromium (Debian's package) screenshot
``REPORT_DIR/index.html`` and runs this. Each picture the page embeds (``calib.report.PICTURES``
present in REPORT_DIR) must be found in the screenshot: its quarter-size copy matched
against the quarter-size screenshot (normalized cross-correlation at least 0.9, the
browser scaling it to the page's width allowed for). Exit 0 when all are there, 3 when
one is missing (not drawn, or a page the browser could not show), 1 when a file is missing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from calib.report import PICTURES  # noqa: E402

MIN_SCORE = 0.9


def best_match(shot: np.ndarray, picture: np.ndarray) -> float:
    """Best normalized cross-correlation of ``picture`` in ``shot`` over the widths a page may give it."""
    best = -1.0
    for width in (picture.shape[1], *range(min(shot.shape[1], picture.shape[1]) - 2, 200, -24)):
        s = width / picture.shape[1]
        p = cv2.resize(picture, (max(int(picture.shape[1] * s), 8), max(int(picture.shape[0] * s), 8)), interpolation=cv2.INTER_AREA)
        if p.shape[0] > shot.shape[0] or p.shape[1] > shot.shape[1]:
            continue
        best = max(best, float(cv2.matchTemplate(shot, p, cv2.TM_CCOEFF_NORMED).max()))
        if best >= MIN_SCORE:
            break
    return best


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("screenshot", type=Path)
    ap.add_argument("report", type=Path)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    shot = cv2.imread(str(args.screenshot), cv2.IMREAD_GRAYSCALE)
    if shot is None:
        print(f"{args.screenshot}: not a readable image", file=sys.stderr)
        return 1
    shot = cv2.resize(shot, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA)
    found = {}
    for part in PICTURES.values():
        for name, _ in part:
            path = args.report / name
            if path.exists():
                pic = cv2.resize(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE), None, fx=0.25, fy=0.25,
                                 interpolation=cv2.INTER_AREA)
                found[name] = round(best_match(shot, pic), 3)
    missing = [n for n, s in found.items() if s < MIN_SCORE]
    out = {"pictures": found, "missing": missing, "ok": bool(found) and not missing}
    print(json.dumps(out) if args.json else "\n".join(f"{n}: {'found' if s >= MIN_SCORE else 'MISSING'} ({s:.3f})"
                                                        for n, s in found.items()))
    if not found:
        print(f"{args.report}: no picture of the report there", file=sys.stderr)
        return 1
    return 0 if not missing else 3


if __name__ == "__main__":
    sys.exit(main())
