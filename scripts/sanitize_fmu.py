#!/usr/bin/env python3
"""Rebuild an FMU's sources/ with AddressSanitizer + UndefinedBehaviorSanitizer
and run the fuzz campaign (scripts/fuzz_fmu.py) against that shared object.

The sources are exactly those the FMU ships (modelDescription.xml's
SourceFiles, compiled from its sources/ folder), built with
-fsanitize=address,undefined -fno-sanitize-recover=undefined, so any
out-of-bounds access, use after free or undefined behaviour aborts the run
with the sanitizer's report. Python is not built with ASan, so the campaign
runs in a subprocess with LD_PRELOAD of the compiler's libasan
(detect_leaks=0 there: Python's own allocations are no FMU leak; the
valgrind script checks leaks).

    python scripts/sanitize_fmu.py                      # every shipped model (hydraulics_c/ tables)
    python scripts/sanitize_fmu.py --fmu x.fmu --sequences 2000
    python scripts/sanitize_fmu.py --model tests/models/mass_spring_damper/mass_spring_damper.toml

Prints one JSON report per FMU (the fuzz counts plus the sanitizer's verdict);
exit status 1 if a sanitizer fired, the run crashed or the fuzzing found anomalies.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def fmus_to_check(fmus, models, folder: Path) -> list:
    """The FMUs given, else the given models (or every registered circuit) built into folder."""
    if fmus:
        return list(fmus)
    from fmu_build.build import build_fmu, registered_models

    return [build_fmu(model, folder) for model in models or sorted(registered_models())]


SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=undefined", "-fno-omit-frame-pointer")


def compiler() -> str:
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc") or "cc"


def libasan() -> str | None:
    """The compiler's ASan runtime (for LD_PRELOAD), or None if it has none."""
    try:
        out = subprocess.run(
            [compiler(), "-print-file-name=libasan.so"], capture_output=True, text=True, timeout=30
        ).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        return None
    return str(Path(out).resolve()) if out and Path(out).is_file() else None


def build_sanitized(fmu: Path, output: Path) -> Path:
    """Compile the FMU's sources/ with ASan + UBSan into output (a .so)."""
    from fmpy import read_model_description

    with tempfile.TemporaryDirectory(prefix="fmu-asan-") as tmp:
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(tmp)
        md = read_model_description(str(Path(tmp) / "modelDescription.xml"), validate=False)
        sources = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
        folder = Path(tmp) / "sources"
        command = [
            compiler(),
            "-std=c99",
            "-O1",
            "-g",
            "-fPIC",
            "-shared",
            *SANITIZE,
            "-I",
            str(folder),
            *(str(folder / s) for s in sources),
            "-o",
            str(output),
            "-lm",
        ]
        result = subprocess.run(command, capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f"sanitizer build failed: {' '.join(command)}\n{result.stderr}")
    return output


def sanitize(fmu: Path, sequences: int, calls: int, seed: int | None, workdir: Path, timeout: float) -> dict:
    runtime = libasan()
    if runtime is None:
        return {"fmu": str(fmu), "skipped": f"{compiler()} has no libasan.so"}
    library = build_sanitized(fmu, workdir / f"{fmu.stem}_asan.so")
    report_file = workdir / f"{fmu.stem}_fuzz.json"
    env = dict(
        os.environ,
        LD_PRELOAD=runtime,
        ASAN_OPTIONS="detect_leaks=0:abort_on_error=1:halt_on_error=1:allocator_may_return_null=1",
        UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1",
    )
    command = [
        sys.executable,
        str(ROOT / "scripts" / "fuzz_fmu.py"),
        "--fmu",
        str(fmu),
        "--library",
        str(library),
        "--sequences",
        str(sequences),
        "--calls",
        str(calls),
        "--json",
        str(report_file),
    ]
    if seed is not None:
        command += ["--seed", str(seed)]
    try:
        result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=timeout, cwd=ROOT)
        returncode, stderr = result.returncode, result.stderr
    except subprocess.TimeoutExpired as e:
        returncode, stderr = (
            "timeout",
            (e.stderr or b"").decode(errors="replace") if isinstance(e.stderr, bytes) else (e.stderr or ""),
        )
    findings = [
        line
        for line in stderr.splitlines()
        if "ERROR: AddressSanitizer" in line or "runtime error:" in line or "SUMMARY: " in line
    ]
    report = json.loads(report_file.read_text()) if report_file.is_file() else None
    return {
        "fmu": str(fmu),
        "library": str(library),
        "exit": returncode,
        "sanitizer_findings": findings[:50],
        "n_sanitizer_findings": len(findings),
        "fuzz": {
            k: report[k]
            for k in (
                "sequences",
                "calls",
                "forged_states",
                "model_failures",
                "n_anomalies",
                "anomalies",
                "n_slow_calls",
                "seconds",
            )
        }
        if report
        else None,
        "stderr_tail": stderr[-3000:] if (returncode != 0 or findings) else "",
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--fmu", type=Path, action="append", help="an FMU (repeatable)")
    source.add_argument("--model", action="append", help="a registered model name or table path (repeatable)")
    parser.add_argument("--sequences", type=int, default=300)
    parser.add_argument("--calls", type=int, default=60)
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds per FMU (default 3600)")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    workdir = Path(tempfile.mkdtemp(prefix="fmu-sanitize-"))
    try:
        fmus = fmus_to_check(args.fmu, args.model, workdir / "fmus")
        failed = False
        for fmu in fmus:
            report = sanitize(Path(fmu), args.sequences, args.calls, args.seed, workdir, args.timeout)
            print(json.dumps(report, indent=1), flush=True)
            failed |= "skipped" not in report and (
                report["exit"] != 0
                or report["n_sanitizer_findings"] > 0
                or not report["fuzz"]
                or report["fuzz"]["n_anomalies"] > 0
            )
        return 1 if failed else 0
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
