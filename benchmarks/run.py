"""Run every benchmark and write ``out/bench.json`` (``make bench``).

Each benchmark times our code and a baseline side by side in this one process and
reports their ratio and the largest difference between their answers.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import camera_sweep
import cell_pipeline
import flop_rate
import frame_pipeline
import inner_loop
import iso9283
import siso_contract_loop
import stage1_noise_region
import sweep_throughput
import vs_6dof_hybrid
from servocell.io import atomic_write_json

BENCHMARKS = {
    "inner_loop_6dof": inner_loop.run,
    "inner_loop_6dof_batch": inner_loop.run_batch,
    "flop_rate": flop_rate.run,
    "camera_adjustment_sweep": camera_sweep.run,
    "frame_pipeline": frame_pipeline.run,
    "sweep_throughput": sweep_throughput.run,
    "cell_pipeline": cell_pipeline.run,
    "iso9283": iso9283.run,
    "vs_6dof_hybrid": vs_6dof_hybrid.run,
    "siso_contract_loop": siso_contract_loop.run,
    "stage1_noise_region": stage1_noise_region.run,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("out/bench.json"))
    parser.add_argument("names", nargs="*", help="benchmarks to run (default: all)")
    args = parser.parse_args()
    names = args.names or list(BENCHMARKS)
    unknown = sorted(set(names) - set(BENCHMARKS))
    if unknown:
        print(f"error: benchmark: expected one of {', '.join(BENCHMARKS)}, got {unknown}")
        raise SystemExit(2)
    results = json.loads(args.out.read_text()) if args.out.exists() else {}
    for name in names:
        t0 = time.perf_counter()
        results[name] = BENCHMARKS[name]()
        print(f"{name}: {json.dumps(results[name])} ({time.perf_counter() - t0:.1f} s)")
    pair = {"inner_loop_6dof", "flop_rate"}
    if pair & set(names) and pair <= set(results):
        # the machine's limit for the loop's RK4 step, beside its real-time factor
        beside = flop_rate.beside_inner_loop(results["inner_loop_6dof"], results["flop_rate"])
        results["inner_loop_6dof"].update(beside)
        print(f"inner_loop_6dof (against flop_rate): {json.dumps(beside)}")
    atomic_write_json(args.out, results)


if __name__ == "__main__":
    main()
