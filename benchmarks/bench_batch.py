"""`estimate batch` on Ray against the same recordings ranged one after another by `estimate run --workers 2`.

    .venv/bin/python benchmarks/bench_batch.py [--recordings 4] [--frames 60] [--rounds 3] [--json] [--no-readme]

``--recordings`` recordings of the default train are rendered once into a temporary directory (the
"parallel" preset, JPEG, each its own seed). Each round ranges them twice, in alternation: one after
another with `estimate run --workers 2` (each a fresh process, as a user runs them: its start and imports
count), and as `estimate batch` does (``estimator.batch.run_batch`` on a Ray started here with 2 CPUs
before the clock starts: Ray's start is excluded, its workers' first imports are not). Throughput is
frames ranged over wall time; the figure is the median over rounds of batch / serial. Once, the batch
also runs on a loopback cluster (`ray start --head --node-ip-address=127.0.0.1`, then ``--address``):
its records must equal the in-process batch's, timings apart.

Targets (issue 20): batch throughput at least 0.9 x the serial runs'; the same results on the loopback
cluster.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from rig_fleet import rig_fleet  # noqa: E402
from targets import Target, add_readme_flag, finish  # noqa: E402

PORT = 6391


def _records(path: Path) -> list[dict]:
    from estimator.evaluate import read_jsonl
    from estimator.records import without_timings

    return [without_timings(r) for r in read_jsonl(path)]


def _prepare(root: Path, n: int, frames: int):
    from estimator.batch import Recording
    from sim.dataset import write_scene
    from sim.rig import default_rig
    from sim.scene import TrainGeometry

    _, train = rig_fleet(root)
    recs = []
    for k in range(n):
        d = root / "rec" / f"r{k}"
        write_scene(d, default_rig(8.0), TrainGeometry(window_height_m=0.793), "parallel", frames,
                    np.random.default_rng(100 + k), fmt="jpg")
        recs.append(Recording(str(train), (str(d),), f"r{k}", "TWL-EXAMPLE-A"))
    return recs


def _serial(recs, out: Path) -> tuple[float, int]:
    cmd = [sys.executable, "-c", "from estimator.cli import main; main()"]
    t = time.perf_counter()
    frames = 0
    for r in recs:
        p = subprocess.run([*cmd, "run", *r.inputs, "--train-config", r.train, "--out", str(out / f"{r.name}.jsonl"),
                            "--workers", "2", "--json"], capture_output=True, text=True, check=True)
        frames += json.loads(p.stdout)["frames"]
    return time.perf_counter() - t, frames


def _batch(recs, out: Path, address: str | None = None) -> tuple[float, int]:
    from estimator.batch import run_batch

    t = time.perf_counter()
    s = run_batch(recs, out, address=address)
    assert all(x["exit_code"] == 0 for x in s), s
    return time.perf_counter() - t, sum(x["frames"] for x in s)


def main() -> int:
    import ray

    ap = argparse.ArgumentParser()
    ap.add_argument("--recordings", type=int, default=4)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    add_readme_flag(ap)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        recs = _prepare(root, args.recordings, args.frames)
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
        try:
            for k in range(args.rounds):
                s_dt, s_frames = _serial(recs, root / f"serial{k}")
                b_dt, b_frames = _batch(recs, root / f"batch{k}")
                rows.append({"serial_s": s_dt, "batch_s": b_dt, "frames": b_frames, "serial_frames": s_frames})
                sys.stderr.write(f"round {k + 1}: serial {s_dt:.1f} s, batch {b_dt:.1f} s ({b_frames} frames)\n")
        finally:
            ray.shutdown()
        same_serial = all(_records(root / "batch0" / "TWL-EXAMPLE-A" / f"{r.name}.jsonl")
                          == _records(root / "serial0" / f"{r.name}.jsonl") for r in recs)
        ray_bin = str(Path(sys.executable).parent / "ray")
        subprocess.run([ray_bin, "start", "--head", "--node-ip-address=127.0.0.1", f"--port={PORT}", "--num-cpus=2",
                        "--include-dashboard=false", "--disable-usage-stats"], check=True, capture_output=True)
        try:
            c_dt, _ = _batch(recs, root / "cluster", address=f"127.0.0.1:{PORT}")
        finally:
            subprocess.run([ray_bin, "stop"], capture_output=True)
        same_cluster = all(_records(root / "cluster" / "TWL-EXAMPLE-A" / f"{r.name}.jsonl")
                           == _records(root / "batch0" / "TWL-EXAMPLE-A" / f"{r.name}.jsonl") for r in recs)
    ratio = float(np.median([(r["frames"] / r["batch_s"]) / (r["serial_frames"] / r["serial_s"]) for r in rows]))
    med = {k: float(np.median([r[k] for r in rows])) for k in ("serial_s", "batch_s")}
    frames = rows[0]["frames"]
    text = (f"{args.recordings} recordings of {args.frames} frames ({frames} in all), medians of {args.rounds} rounds:\n\n"
            "| how | wall time | frames/s |\n|---|---|---|\n"
            f"| one after another, `estimate run --workers 2` each | {med['serial_s']:.1f} s | {frames / med['serial_s']:.2f} |\n"
            f"| `estimate batch`, Ray here (2 CPUs; its start excluded) | {med['batch_s']:.1f} s | {frames / med['batch_s']:.2f} |\n"
            f"| `estimate batch` on a loopback cluster (once) | {c_dt:.1f} s | {frames / c_dt:.2f} |\n\n"
            f"Batch records the same as the serial runs' (timings apart): {'yes' if same_serial else 'NO'}; "
            f"the cluster's the same as the in-process batch's: {'yes' if same_cluster else 'NO'}.")
    targets = [Target("batch throughput over one-after-another `estimate run --workers 2` (median of rounds)", ratio,
                      ">=", 0.9, "", "issue 20", ".2f"),
               Target("the loopback cluster's records the same as the in-process batch's (1 yes, 0 no)",
                      float(same_cluster), "==", 1.0, "", "issue 20", ".0f")]
    stream = sys.stderr if args.json else sys.stdout
    print(text, file=stream)
    code = finish("bench_batch", text, targets, readme=not args.no_readme, out=stream,
                  note=f"{args.recordings} recordings x {args.frames} frames, {args.rounds} rounds")
    if args.json:
        print(json.dumps({"rounds": rows, "ratio": ratio, "same_serial": same_serial, "same_cluster": same_cluster,
                          "targets": [t.as_dict() for t in targets], "exit_code": code}))
    return code


if __name__ == "__main__":
    sys.exit(main())
