"""Export Ultralytics YOLOv8n-seg (built from its yaml, random weights) to ONNX at 640 x 640.

Runs in the optional peer environment only (``make bench-peer`` creates
``.venv-peer`` with ``torch==2.14.1 torchvision==0.29.1 ultralytics``;
Ultralytics is AGPL and never a dependency of the product). Random weights
time the same as trained ones: the graph is what costs.

    .venv-peer/bin/python benchmarks/peer_export.py OUT.onnx
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path


def main() -> None:
    out = Path(sys.argv[1]).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("YOLO_OFFLINE", "1")  # no update checks
    from ultralytics import YOLO

    with tempfile.TemporaryDirectory() as tmp:  # Ultralytics writes next to the working directory
        os.chdir(tmp)
        model = YOLO("yolov8n-seg.yaml")  # the architecture only: nothing is downloaded
        exported = model.export(format="onnx", imgsz=640, dynamic=False, simplify=False, opset=17)
        shutil.move(str(exported), out)
    sys.stderr.write(f"wrote {out}\n")


if __name__ == "__main__":
    main()
