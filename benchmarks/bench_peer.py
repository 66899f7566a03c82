"""Our segmenter against Ultralytics YOLOv8n-seg, side by side in one process and one onnxruntime.

    .venv/bin/python benchmarks/bench_peer.py PEER.onnx [--model DIR] [--frames 20] [--json] [--no-readme]

``PEER.onnx`` is YOLOv8n-seg exported at 640 x 640 by ``benchmarks/peer_export.py``
in the peer environment (``make bench-peer`` does both). Both models run in
this process's onnxruntime with 2 intra-op threads, on the same decoded
1280 x 720 benchmark frames, through the product's segmenters: ours
(``--segmenter model:DIR``, default the shipped model: resize, network,
instances) and ``--segmenter yolov8:PEER.onnx`` (letterbox, network, decode,
NMS, masks). Also the input preparation and network alone (``session.run``) for each. Medians of
five passes, interleaved so that the machine's noise hits both alike.

Targets (issue 6): ours' ms/frame (pre- and post-processing included) at most
a quarter of YOLOv8n-seg's, and at most 15 ms per 1280 x 720 frame on 2
cores (the segmentation budget). Exit code 3 when one is missed; the results
and the target table go into this benchmark's block of benchmarks/README.md
unless ``--no-readme``; ``--json``: one JSON object on stdout, the tables on
stderr.
"""

from __future__ import annotations

import argparse
import glob
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from estimator.learned import SHIPPED_MODEL_DIR, ModelSegmenter
from estimator.yolov8 import YoloV8Segmenter, letterbox

sys.path.insert(0, str(Path(__file__).parent))
from targets import Target, add_readme_flag, finish  # noqa: E402

TARGET_RATIO = 0.25  # issue 6: ours at most a quarter of YOLOv8n-seg's time
BUDGET_MS = 15.0  # issue 6: segmentation at most 15 ms per 1280x720 frame on 2 cores


def _ms(fn, frames) -> float:
    t = time.perf_counter()
    for f in frames:
        fn(f)
    return (time.perf_counter() - t) / len(frames) * 1000.0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("peer", type=Path)
    ap.add_argument("--model", type=Path, default=SHIPPED_MODEL_DIR)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--data", type=Path, default=Path("out/bench-estimator/pitch8/parallel"))
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout (the tables on stderr)")
    add_readme_flag(ap)
    args = ap.parse_args()
    cv2.setNumThreads(2)
    files = sorted(glob.glob(str(args.data / "frame_*.jpg")))[: args.frames]
    if not files:  # no rendered benchmark scene: render a few frames of one
        from sim.dataset import write_scene
        from sim.rig import default_rig
        from sim.scene import TrainGeometry

        args.data = Path("out/bench-peer/parallel")
        write_scene(args.data, default_rig(8.0), TrainGeometry(window_height_m=0.793), "parallel", args.frames,
                    np.random.default_rng(7), fmt="jpg")
        files = sorted(glob.glob(str(args.data / "frame_*.jpg")))
    frames = [cv2.imread(f) for f in files]
    ours = ModelSegmenter(args.model, threads=2)
    peer = YoloV8Segmenter(args.peer, threads=2)
    net_ours = lambda im: ours.session.run(None, {ours.input_name: ours.input_tensor(im)})
    net_peer = lambda im: peer.session.run(None, {peer.input_name: letterbox(im, peer.input_hw)[0]})
    runs = {"ours": ours.segment, "peer": peer.segment, "ours_net": net_ours, "peer_net": net_peer}
    for fn in runs.values():  # warm up
        fn(frames[0])
    times = {k: [] for k in runs}
    for _ in range(5):
        for k, fn in runs.items():
            times[k].append(_ms(fn, frames))
    med = {k: float(np.median(v)) for k, v in times.items()}
    ratio = med["ours"] / med["peer"]
    summary = {"frames": len(frames), "frame_hw": list(frames[0].shape[:2]),
               "ours": {"model": str(args.model), "input_hw": list(ours.input_hw), "ms_per_frame": med["ours"],
                        "network_ms": med["ours_net"], "parameters": ours.card.get("parameters")},
               "yolov8n_seg": {"model": str(args.peer), "input_hw": list(peer.input_hw), "ms_per_frame": med["peer"],
                               "network_ms": med["peer_net"]},
               "ratio": ratio, "target_ratio": TARGET_RATIO, "budget_ms": BUDGET_MS}
    text = (f"{len(frames)} decoded {frames[0].shape[1]}x{frames[0].shape[0]} frames, onnxruntime with 2 threads, "
            "medians of five interleaved passes:\n\n"
            "| segmenter | input | ms/frame (pre + network + post) | input preparation + network |\n|---|---|---|---|\n"
            f"| ours ({summary['ours']['parameters']} parameters) | {ours.input_hw[1]}x{ours.input_hw[0]} | {med['ours']:.1f} | {med['ours_net']:.1f} |\n"
            f"| YOLOv8n-seg (Ultralytics export) | {peer.input_hw[1]}x{peer.input_hw[0]} | {med['peer']:.1f} | {med['peer_net']:.1f} |\n"
            f"\nours / YOLOv8n-seg: {ratio:.3f}")
    targets = [Target("ours' ms/frame / YOLOv8n-seg's", ratio, "<=", TARGET_RATIO, "", "issue 6"),
               Target("ours' ms/frame, pre- and post-processing included", med["ours"], "<=", BUDGET_MS, "ms", "issue 6", ".1f")]
    stream = sys.stderr if args.json else sys.stdout
    print(text, file=stream)
    code = finish("bench_peer", text, targets, readme=not args.no_readme, out=stream,
                  note=f"peer model {args.peer}, our model {args.model}")
    if args.json:
        print(json.dumps({**summary, "targets": [t.as_dict() for t in targets], "ok": code == 0, "exit_code": code}))
    return code


if __name__ == "__main__":
    sys.exit(main())
