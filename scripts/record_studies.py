"""The records of the two seed 000 studies whose tables the docs show: `cosim compare-coupling`
and `cosim small-volume`, each with its default settings, as the commands print them.

    python scripts/record_studies.py [--only compare_coupling|small_volume]

Writes scripts/results/compare_coupling.json and small_volume.json ({"table": the study's
Markdown table, "command", "machine", "date", "wall_s"}); the documentation site renders
them (`<!-- generate: benchmarks compare_coupling -->`), so its tables are the studies' own
output, not copies. Minutes of work on two cores (small-volume is the longer one).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from bench_common import machine

RESULTS = Path(__file__).parent / "results"


def _record(name: str, command: str, run) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        result = run(Path(tmp) / name)
        wall = time.perf_counter() - t
    if result.interrupted:
        raise SystemExit(f"{name}: interrupted; no record written")
    record = {
        "command": command,
        "table": result.table,
        "wall_s": wall,
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "machine": machine(("numpy", "scipy", "fmpy")),
    }
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(record, indent=2) + "\n")
    print(f"{name}: {wall:.1f} s; record {path}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=("compare_coupling", "small_volume"))
    args = ap.parse_args(argv)
    from cosim.study.coupling import compare_coupling, small_volume_study

    if args.only in (None, "compare_coupling"):
        _record(
            "compare_coupling", "cosim compare-coupling", lambda out: compare_coupling(output_dir=out, progress=False)
        )
    if args.only in (None, "small_volume"):
        _record("small_volume", "cosim small-volume", lambda out: small_volume_study(output_dir=out, progress=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
