"""Throughput of `cosim study`: cases per minute on the crane with 1 and 2 Dask
workers, and Dask's dispatch overhead per case against a bare ProcessPoolExecutor running the
same case function on the same cases. A benchmark, not a test: it prints its numbers.

    python scripts/bench_study.py [--cases 32] [--repeat 3] [--durations 0.5,10]

Each timing starts with the workers up and warm (one case each run first), so it measures
the dispatch and the cases, not the start of the processes; the start of a LocalCluster and
one end-to-end run_study are timed on their own.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from bench_common import machine

from cosim.study.engine import _client, case_specs, load_study, run_case, run_study

STUDY = """
inputs = ["lift.u=step:10@0.1"]
duration = {duration}
[factors]
"pump.p" = {{start = 7e6, stop = 9e6, num = {n}}}
[[responses]]
signal = "lift.pA"
kind = "max"
"""


def _specs(study):
    return case_specs(study, study.cases, None)


def _dask(specs, workers, repeat):
    """The cases on the study's own local cluster (cosim.study.engine._client: its configuration):
    the median wall time of ``repeat`` runs of all of them, and the cluster's start time."""
    from dask.distributed import wait

    t0 = time.perf_counter()
    client, cluster = _client(workers, None)
    walls = []
    try:
        started = time.perf_counter() - t0
        wait(client.map(run_case, specs[:workers], pure=False))  # warm: imports, FMU load
        for _ in range(repeat):
            t = time.perf_counter()
            rows = client.gather(client.map(run_case, specs, pure=False))
            walls.append(time.perf_counter() - t)
            assert all(r["status"] == "done" for r in rows), rows
    finally:
        client.close()
        cluster.close()
    return statistics.median(walls), started


def _pool(specs, workers, repeat):
    walls = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        list(pool.map(run_case, specs[:workers]))
        for _ in range(repeat):
            t = time.perf_counter()
            rows = list(pool.map(run_case, specs))
            walls.append(time.perf_counter() - t)
            assert all(r["status"] == "done" for r in rows), rows
    return statistics.median(walls)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=32)
    ap.add_argument("--repeat", type=int, default=3, help="timings per configuration; the median is reported")
    ap.add_argument("--durations", default="0.5,10", help="simulated s per case, comma-separated")
    ap.add_argument(
        "--json",
        default=str(Path(__file__).parent / "results" / "bench_study.json"),
        help="where to write the record (default scripts/results/bench_study.json)",
    )
    args = ap.parse_args(argv)
    print(
        f"{os.cpu_count()} cores; {args.cases} crane cases per timing (step input, pump.p varied), "
        f"median of {args.repeat}"
    )
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for duration in (float(d) for d in args.durations.split(",")):
            f = Path(tmp) / f"bench_{duration:g}.toml"
            f.write_text(STUDY.format(duration=duration, n=args.cases))
            study = load_study(f)
            specs = _specs(study)
            print(f"\n{duration:g} s cases")
            serial = []
            for s in specs[:4]:
                serial.append(run_case(s)["wall_time_s"])
            one = sum(serial) / len(serial)
            print(f"  one case in this process: {one * 1e3:.1f} ms")
            per = {}
            for w in (1, 2):
                dask_wall, started = _dask(specs, w, args.repeat)
                pool_wall = _pool(specs, w, args.repeat)
                per[w] = dask_wall
                rows.append(
                    {
                        "case_s": duration,
                        "workers": w,
                        "dask_cases_per_min": 60 * len(specs) / dask_wall,
                        "pool_cases_per_min": 60 * len(specs) / pool_wall,
                        "dask_overhead_ms_per_case": (dask_wall - pool_wall) / len(specs) * 1e3,
                        "one_case_ms": one * 1e3,
                        "cluster_start_s": started,
                    }
                )
                print(
                    f"  {w} worker(s): dask {60 * len(specs) / dask_wall:7.0f} cases/min, "
                    f"process pool {60 * len(specs) / pool_wall:7.0f} cases/min; dask overhead "
                    f"{(dask_wall - pool_wall) / len(specs) * 1e3:+.1f} ms/case "
                    f"(LocalCluster start {started:.2f} s)"
                )
            rows[-1]["speedup_2_vs_1"] = per[1] / per[2]
            print(f"  speed-up 2 vs 1 Dask workers: {per[1] / per[2]:.2f}x")
            t = time.perf_counter()
            run_study(study, Path(tmp) / f"out_{duration:g}", workers=2, progress=False, plots=False)
            wall = time.perf_counter() - t
            rows[-1]["run_study_end_to_end_s"] = wall
            print(
                f"  run_study end to end, 2 workers (cluster start, FMU check, CSV rows): {wall:.2f} s, "
                f"{60 * len(specs) / wall:.0f} cases/min"
            )
    lines = [
        "| case [s simulated] | workers | Dask [cases/min] | process pool [cases/min] | "
        "Dask overhead [ms/case] | 2 vs 1 Dask workers | run_study end to end [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case_s']:g} | {r['workers']} | {r['dask_cases_per_min']:.0f} | "
            f"{r['pool_cases_per_min']:.0f} | {r['dask_overhead_ms_per_case']:+.1f} | "
            f"{r.get('speedup_2_vs_1', float('nan')):.2f}× | "
            f"{r.get('run_study_end_to_end_s', float('nan')):.2f} |".replace("| nan× |", "| |").replace(
                "| nan |", "| |"
            )
        )
    table = "\n".join(lines)
    print("\n" + table)
    record = {
        "cases": args.cases,
        "repeat": args.repeat,
        "machine": machine(("numpy", "dask", "distributed", "fmpy")),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "rows": rows,
        "table": table,
    }
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(record, indent=2) + "\n")
    print(f"record: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
