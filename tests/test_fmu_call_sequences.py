"""Any call sequence: random FMI calls, allowed by the state machine or not, with
values in and out of range, never crash the FMU and never return NaN or inf from a
call it accepts. Run in a subprocess each, so a crash is a failed test, not a dead
test session."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).parent


@pytest.mark.parametrize("kind", ["cs", "me"])
@pytest.mark.parametrize("seed", [1, 2])
def test_random_call_sequences_never_crash_or_return_non_finite_values(jib_fmu, kind, seed):
    script = f"""
import json, sys
sys.path.insert(0, {str(TESTS)!r})
from fmu_support import random_call_sequence
print(json.dumps(random_call_sequence({str(jib_fmu)!r}, {kind!r}, {seed}, 3000)))
"""
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"the process died (exit {result.returncode}): {result.stderr[-2000:]}"
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["anomalies"] == []
    accepted = report["accepted"]
    # the sequence really reached the running states, not only refusals before initialization
    stepping = "doStep" if kind == "cs" else "getDerivatives"
    assert accepted.get(stepping, 0) > 10, accepted
    assert accepted.get("exitInitializationMode", 0) > 5 and accepted.get("setFMUstate", 0) > 5, accepted
    assert report["refused"] > 100  # and refusals were exercised too
