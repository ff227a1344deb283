"""Probe: memory and wall time of long `cosim run`s at rest (all valves 0 V).

Each run is a fresh `cosim run --input lift.u=0 --duration D --no-plots` process
writing into a temporary folder; its peak resident memory comes from the kernel's
accounting of that child (os.wait4 → ru_maxrss), its wall time from the clock. Rows
stream to results.csv and the run keeps a bounded decimated copy in memory, so the
peak should not grow with D. Slow (1 h simulated takes minutes; 10 h, tens of
minutes): not part of the test suite, which runs a short smoke version
(tests/test_reliability_runs.py).

    python scripts/probe_long_run.py                 # 3600 s and 36000 s
    python scripts/probe_long_run.py --durations 600,3600
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def probe(duration: float, folder: Path) -> dict:
    out = folder / f"run_{duration:g}s"
    cmd = [
        sys.executable,
        "-m",
        "cosim",
        "run",
        "--input",
        "lift.u=0",
        "--duration",
        f"{duration:g}",
        "--no-plots",
        "--no-progress",
        "-o",
        str(out),
    ]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    stdout, stderr = proc.stdout.read().decode(), proc.stderr.read().decode()
    code = os.waitstatus_to_exitcode(status)
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").is_file() else {}
    csv_bytes = (out / "results.csv").stat().st_size if (out / "results.csv").is_file() else 0
    return {
        "duration_s": duration,
        "exit_code": code,
        "wall_s": wall,
        "peak_rss_MB": usage.ru_maxrss / 1024,
        "rows_recorded": summary.get("rows_recorded"),
        "rows_in_memory": summary.get("rows_in_memory"),
        "results_csv_MB": csv_bytes / 1e6,
        "us_per_macro_step": summary.get("us_per_macro_step"),
        "stderr": stderr.strip()[-300:] if code else "",
        "stdout_tail": stdout.strip()[-200:],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--durations", default="3600,36000", help="comma-separated simulated seconds")
    ap.add_argument("--keep", help="folder to keep the runs in (default: a temporary folder, removed)")
    args = ap.parse_args()
    durations = [float(x) for x in args.durations.split(",") if x.strip()]
    rows = []
    with tempfile.TemporaryDirectory(prefix="probe-long-run-") as tmp:
        folder = Path(args.keep) if args.keep else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        print("| simulated [s] | wall [s] | peak RSS [MB] | rows recorded | rows in memory | results.csv [MB] | exit |")
        print("|---|---|---|---|---|---|---|")
        for d in durations:
            r = probe(d, folder)
            rows.append(r)
            print(
                f"| {d:g} | {r['wall_s']:.1f} | {r['peak_rss_MB']:.0f} | {r['rows_recorded']} | "
                f"{r['rows_in_memory']} | {r['results_csv_MB']:.0f} | {r['exit_code']} |",
                flush=True,
            )
            if r["exit_code"]:
                print(r["stderr"], file=sys.stderr)
    print(json.dumps(rows, indent=2))
    return 0 if all(r["exit_code"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
