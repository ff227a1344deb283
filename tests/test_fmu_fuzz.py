"""The permanent fuzzing, short: property-based random FMI call sequences
(scripts/fuzz_fmu.py, hypothesis, derandomized so CI runs the same sequences
every time), the same campaign against an ASan + UBSan build of the FMU's
shipped sources (marker `slow`; skipped without libasan), and a valgrind leak
check over instantiate/step/state/free cycles (skipped without valgrind).
Each runs in a subprocess, so a crash is a failed test, not a dead session.
The long campaigns are the scripts themselves (--sequences N)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def run_script(name: str, *args, timeout=300) -> tuple[int, list[dict], str]:
    result = subprocess.run(
        [sys.executable, str(SCRIPTS / name), *map(str, args)], capture_output=True, text=True, timeout=timeout
    )
    reports, text = [], result.stdout
    decoder = json.JSONDecoder()
    position = text.find("{")
    while position >= 0:
        report, end = decoder.raw_decode(text, position)
        reports.append(report)
        position = text.find("{", end)
    return result.returncode, reports, result.stderr


@pytest.fixture(params=["jib", "msd"])
def fmu(request):
    return request.getfixturevalue(f"{request.param}_fmu")


def test_random_call_sequences_keep_every_property(fmu):
    """No crash, no hang, no non-finite value with fmi2OK, FMI 2.0's state machine,
    forged states refused or harmless (properties: scripts/fuzz_fmu.py's docstring)."""
    code, reports, stderr = run_script("fuzz_fmu.py", "--fmu", fmu, "--sequences", 25, "--calls", 50)
    assert reports, stderr[-3000:]
    report = reports[0]
    assert report["anomalies"] == [], report["anomalies"][:5]
    assert code == 0, stderr[-3000:]
    assert report["sequences"] == 25 and report["slow_calls"] == []
    # the sequences reached the running states and exercised refusals and forged states
    assert report["accepted"].get("doStep", 0) > 10 and report["accepted"].get("exitInitializationMode", 0) > 5
    assert report["accepted"].get("setFMUstate", 0) > 5 and sum(report["refused"].values()) > 100
    assert report["forged_states"]["refused"] > 5


def test_fuzz_campaign_is_deterministic(msd_fmu):
    """Derandomized: the same counts twice (CI sees the same sequences every run)."""
    first = run_script("fuzz_fmu.py", "--fmu", msd_fmu, "--sequences", 5, "--calls", 20)[1][0]
    second = run_script("fuzz_fmu.py", "--fmu", msd_fmu, "--sequences", 5, "--calls", 20)[1][0]
    for key in ("calls", "accepted", "refused", "forged_states", "model_failures"):
        assert first[key] == second[key], key


def _has_libasan() -> bool:
    sys.path.insert(0, str(SCRIPTS))
    from sanitize_fmu import libasan

    return libasan() is not None


@pytest.mark.slow
def test_sanitizer_build_runs_the_fuzzing_clean(fmu):
    if not _has_libasan():
        pytest.skip("the C compiler has no libasan.so (AddressSanitizer runtime)")
    code, reports, stderr = run_script("sanitize_fmu.py", "--fmu", fmu, "--sequences", 15, "--calls", 40)
    assert reports, stderr[-3000:]
    report = reports[0]
    assert report["n_sanitizer_findings"] == 0, report["sanitizer_findings"] + [report["stderr_tail"]]
    assert report["exit"] == 0 and code == 0, report["stderr_tail"]
    assert report["fuzz"]["n_anomalies"] == 0 and report["fuzz"]["calls"] > 100


def test_valgrind_finds_no_leak_over_instance_and_state_cycles(fmu):
    if not shutil.which("valgrind"):
        pytest.skip("valgrind not installed")
    code, reports, stderr = run_script("valgrind_fmu.py", "--fmu", fmu, "--cycles", 3, "--steps", 20)
    assert reports, stderr[-3000:]
    report = reports[0]
    assert report["exit"] == 0 and code == 0, report["log_tail"]
    assert report["errors"] == 0
    assert report["definitely_lost_bytes"] == report["indirectly_lost_bytes"] == report["possibly_lost_bytes"] == 0
    assert report["allocations"] > 10  # the cycles really ran
