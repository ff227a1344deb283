"""Throughput of `cosim study` (issue 11): cases per minute on the crane with 1 and 2 Dask
workers, and Dask's dispatch overhead per case against a bare ProcessPoolExecutor running the
same case function on the same cases. A benchmark, not a test: it prints its numbers.

    python scripts/bench_study.py [--cases 24] [--durations 0.5,10]

Each timing starts with the workers up and warm (one case each run first), so it measures
the dispatch and the cases, not the start of the processes; the start of a LocalCluster and
one end-to-end run_study are timed on their own.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from cosim.study import _client, case_specs, load_study, run_case, run_study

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


def _dask(specs, workers):
    """The cases on the study's own local cluster (cosim.study._client: its configuration)."""
    from dask.distributed import wait

    t0 = time.perf_counter()
    client, cluster = _client(workers, None)
    try:
        started = time.perf_counter() - t0
        wait(client.map(run_case, specs[:workers], pure=False))   # warm: imports, FMU load
        t = time.perf_counter()
        rows = client.gather(client.map(run_case, specs, pure=False))
        wall = time.perf_counter() - t
    finally:
        client.close()
        cluster.close()
    assert all(r["status"] == "done" for r in rows), rows
    return wall, started


def _pool(specs, workers):
    with ProcessPoolExecutor(max_workers=workers) as pool:
        list(pool.map(run_case, specs[:workers]))
        t = time.perf_counter()
        rows = list(pool.map(run_case, specs))
        wall = time.perf_counter() - t
    assert all(r["status"] == "done" for r in rows), rows
    return wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=24)
    ap.add_argument("--durations", default="0.5,10", help="simulated s per case, comma-separated")
    args = ap.parse_args(argv)
    print(f"{os.cpu_count()} cores; {args.cases} crane cases per timing (step input, pump.p varied)")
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
                dask_wall, started = _dask(specs, w)
                pool_wall = _pool(specs, w)
                per[w] = dask_wall
                print(f"  {w} worker(s): dask {60 * len(specs) / dask_wall:7.0f} cases/min, "
                      f"process pool {60 * len(specs) / pool_wall:7.0f} cases/min; dask overhead "
                      f"{(dask_wall - pool_wall) / len(specs) * 1e3:+.1f} ms/case "
                      f"(LocalCluster start {started:.2f} s)")
            print(f"  speed-up 2 vs 1 Dask workers: {per[1] / per[2]:.2f}x")
            t = time.perf_counter()
            run_study(study, Path(tmp) / f"out_{duration:g}", workers=2, progress=False)
            wall = time.perf_counter() - t
            print(f"  run_study end to end, 2 workers (cluster start, FMU check, CSV rows): {wall:.2f} s, "
                  f"{60 * len(specs) / wall:.0f} cases/min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
