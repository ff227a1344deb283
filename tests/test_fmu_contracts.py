"""FMI contracts every FMU built by fmu_build must meet, on the jib hydraulics and
on the mass-spring-damper test model: validation, binary hygiene, FMU state
round trips (also across processes), reset, independent instances, rebuild
from sources/."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu as fmpy_validate
from fmu_support import DRIVES, Instance, extract, run_cs

from fmu_build.validate import validate_fmu

H = 1e-3
TESTS = Path(__file__).parent


@pytest.fixture(params=["jib", "msd"])
def model(request):
    """(key, FMU path) for each model under test."""
    return request.param, request.getfixturevalue(f"{request.param}_fmu")


def trajectory(fmu, key, t0, n, start_values=None, inst=None):
    outputs, inputs = DRIVES[key]
    own = inst is None
    inst = inst or Instance(fmu).initialize(start_values)
    rows = run_cs(inst, t0, n, H, outputs, inputs)
    if own:
        inst.free()
    return rows


def test_fmpy_validation_and_own_checks_find_nothing(model):
    _, fmu = model
    assert fmpy_validate(str(fmu)) == []
    assert validate_fmu(fmu) == []


def test_fmu_manipulation_toolbox_finds_it_compliant(model):
    """A third, independent checker (fmutool -check: XSD conformity and FMI-2 semantics), if installed."""
    tool = shutil.which("fmutool", path=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    if not tool:
        pytest.skip("fmu-manipulation-toolbox not installed (pip install fmu-manipulation-toolbox)")
    _, fmu = model
    result = subprocess.run([tool, "-input", str(fmu), "-check"], capture_output=True, text=True, timeout=120)
    report = result.stdout + result.stderr
    assert result.returncode == 0, report
    assert "compliant with FMI-2.0" in report and "No semantic error" in report, report


def test_binary_exports_only_fmi2_and_needs_only_libc_libm(model):
    """Read with binutils, independently of fmu_build.validate's own ELF reader."""
    if not shutil.which("readelf"):
        pytest.skip("readelf not installed")
    _, fmu = model
    binary = next((extract(fmu) / "binaries" / "linux64").glob("*.so"))
    symbols = subprocess.run(["readelf", "--dyn-syms", "-W", str(binary)], capture_output=True, text=True).stdout
    defined = [
        line.split()[-1]
        for line in symbols.splitlines()
        if len(line.split()) >= 8 and line.split()[4] in ("GLOBAL", "WEAK") and line.split()[6] != "UND"
    ]
    assert defined and all(name.startswith("fmi2") for name in defined), defined
    assert "fmi2DoStep" in defined and "fmi2GetDerivatives" in defined
    dynamic = subprocess.run(["readelf", "-d", str(binary)], capture_output=True, text=True).stdout
    needed = {line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line}
    assert needed <= {"libc.so.6", "libm.so.6"}, needed


def test_get_and_set_fmu_state_reproduce_the_trajectory_bit_for_bit(model):
    key, fmu = model
    inst = Instance(fmu).initialize()
    trajectory(fmu, key, 0.0, 40, inst=inst)
    state = inst.fmu.getFMUstate()
    first = trajectory(fmu, key, 40 * H, 60, inst=inst)
    inst.fmu.setFMUstate(state)
    again = trajectory(fmu, key, 40 * H, 60, inst=inst)
    assert first == again  # exact equality of every double
    # the same through serialized bytes, in this instance ...
    blob = inst.fmu.serializeFMUstate(state)
    restored = inst.fmu.deSerializeFMUstate(blob)
    inst.fmu.setFMUstate(restored)
    assert trajectory(fmu, key, 40 * H, 60, inst=inst) == first
    inst.fmu.freeFMUstate(state)
    inst.fmu.freeFMUstate(restored)
    inst.free()


def test_serialized_state_restores_in_another_process(model, tmp_path):
    key, fmu = model
    inst = Instance(fmu).initialize()
    trajectory(fmu, key, 0.0, 30, inst=inst)
    state = inst.fmu.getFMUstate()
    (tmp_path / "state.bin").write_bytes(inst.fmu.serializeFMUstate(state))
    here = trajectory(fmu, key, 30 * H, 50, inst=inst)
    inst.free()
    script = f"""
import json, sys
sys.path.insert(0, {str(TESTS)!r})
from fmu_support import DRIVES, Instance, run_cs
inst = Instance({str(fmu)!r})  # freshly instantiated, never initialized
inst.fmu.setFMUstate(inst.fmu.deSerializeFMUstate(open({str(tmp_path / "state.bin")!r}, "rb").read()))
outputs, inputs = DRIVES[{key!r}]
print(json.dumps(run_cs(inst, {30 * H!r}, 50, {H!r}, outputs, inputs)))
"""
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout.strip().splitlines()[-1]) == here  # JSON keeps doubles exactly


def test_foreign_or_damaged_state_bytes_are_refused(model, msd_fmu):
    key, fmu = model
    inst = Instance(fmu).initialize()
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    with pytest.raises(FMICallException):
        inst.fmu.deSerializeFMUstate(blob[:-8])
    assert "is not a state of this FMU" in inst.errors()[-1]
    damaged = blob[:20] + bytes([blob[20] ^ 0x01]) + blob[21:]  # one character of the GUID
    with pytest.raises(FMICallException):
        inst.fmu.deSerializeFMUstate(damaged)
    assert "GUID" in inst.errors()[-1]
    flipped = blob[:-3] + bytes([blob[-3] ^ 0x10]) + blob[-2:]  # one bit of the state itself
    with pytest.raises(FMICallException):
        inst.fmu.deSerializeFMUstate(flipped)
    assert "damaged" in inst.errors()[-1]
    inst.free()


def test_a_model_exchange_state_is_refused_by_a_co_simulation_instance(model):
    key, fmu = model
    me = Instance(fmu, kind="me").initialize()  # now in event mode
    blob = me.fmu.serializeFMUstate(me.fmu.getFMUstate())
    me.free()
    cs = Instance(fmu)
    with pytest.raises(FMICallException):
        cs.fmu.setFMUstate(cs.fmu.deSerializeFMUstate(blob))
    assert "eventMode" in cs.errors()[-1]
    cs.free()


def test_reset_gives_a_fresh_run_identical_to_the_first(model):
    """After a run with a changed parameter, fmi2Reset is a fresh instantiate: the table's
    start values are back, and the run equals that of a never-touched instance."""
    key, fmu = model
    parameter, value = {"jib": ("pump.p", 5e6), "msd": ("spring.k", 400.0)}[key]
    fresh = trajectory(fmu, key, 0.0, 80)
    inst = Instance(fmu).initialize({parameter: value})
    changed = trajectory(fmu, key, 0.0, 80, inst=inst)
    assert changed != fresh
    inst.fmu.reset()
    inst.initialize()
    assert inst.get([parameter]) != [value]
    assert trajectory(fmu, key, 0.0, 80, inst=inst) == fresh
    inst.fmu.reset()
    inst.initialize({parameter: value})
    assert trajectory(fmu, key, 0.0, 80, inst=inst) == changed
    inst.free()


def test_two_instances_in_one_process_do_not_interfere(model):
    key, fmu = model
    parameter, value = {"jib": ("pump.p", 5e6), "msd": ("spring.k", 400.0)}[key]
    alone_a = trajectory(fmu, key, 0.0, 60)
    alone_b = trajectory(fmu, key, 0.0, 60, start_values={parameter: value})
    assert alone_a != alone_b
    a = Instance(fmu, name="a").initialize()
    b = Instance(fmu, name="b").initialize({parameter: value})
    outputs, inputs = DRIVES[key]
    rows_a, rows_b = [], []
    for k in range(60):  # interleaved steps
        rows_a += run_cs(a, k * H, 1, H, outputs, inputs)
        rows_b += run_cs(b, k * H, 1, H, outputs, inputs)
    a.free()
    b.free()
    assert rows_a == alone_a and rows_b == alone_b


def test_fmpy_compile_rebuilds_a_working_binary_from_sources(jib_fmu, tmp_path, monkeypatch):
    """`fmpy compile` on the FMU with its binary removed (CMake, fmpy's CMakeLists)."""
    stripped = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(jib_fmu) as source, zipfile.ZipFile(stripped, "w") as target:
        for item in source.infolist():
            if not item.filename.startswith("binaries/"):
                target.writestr(item, source.read(item))
    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")  # venv's cmake
    if not shutil.which("cmake"):
        pytest.skip("cmake not installed (pip install cmake: it is in the test extra)")
    result = subprocess.run(
        [sys.executable, "-m", "fmpy", "compile", str(stripped)], capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stdout + result.stderr
    with zipfile.ZipFile(stripped) as archive:
        assert "binaries/linux64/jib_hydraulics.so" in archive.namelist()
    original = np.array(trajectory(jib_fmu, "jib", 0.0, 100))
    rebuilt = np.array(trajectory(stripped, "jib", 0.0, 100))
    # same C code, another compiler invocation (CMake Release -O3 vs -O2): equal to rounding
    np.testing.assert_allclose(rebuilt, original, rtol=1e-12, atol=1e-9)
