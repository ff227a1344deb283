"""SSP packages from others are opened within stated limits (cosim/fmi/archive.py,
cosim/fmi/package.py): a zip bomb, too many members, a member path that leaves the folder,
too many components or steps are each refused with one line and exit 2, before anything
is inflated or computed, the output left alone and no temporary folder left behind; a run
ended by SIGTERM removes its temporary folders and its worker processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
import tracemalloc
import zipfile
from pathlib import Path

import pytest
from faulty_fmu import build_faulty_fmu
from test_ssp_import import CHAIN, COUNTER, FEED1, FEED2, MODELS, write_ssp

import cosim.fmi.package  # noqa: F401  (imported before memory is measured)
import cosim.fmi.ssp_import  # noqa: F401
from cosim.cli.main import main
from cosim.fmi.archive import LIMITS
from cosim.fmi.package import MAX_COMPONENTS, MAX_STEPS, SSP_LIMITS

COSIM = Path(sys.executable).parent / "cosim"
BOMB_BYTES = 128 << 20  # inflated; deflated zeros take ~1/1000 of it on disk


@pytest.fixture(scope="module")
def fmus(build_fmu_factory):
    return {
        "counter": build_fmu_factory(MODELS / "counter" / "counter.toml"),
        "feedthrough": build_fmu_factory(MODELS / "feedthrough" / "feedthrough.toml"),
    }


@pytest.fixture
def tmpdir_of_run(tmp_path, monkeypatch) -> Path:
    """The folder where this process's temporary folders go during the test."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    return tmp


def add_zeros(archive: Path, name: str, size: int = BOMB_BYTES) -> None:
    """A member of ``size`` zero bytes, deflated, written in chunks (never whole in memory)."""
    info = zipfile.ZipInfo(name)
    info.compress_type = zipfile.ZIP_DEFLATED
    with zipfile.ZipFile(archive, "a") as z, z.open(info, "w", force_zip64=True) as f:
        chunk = bytes(1 << 20)
        for _ in range(size // len(chunk)):
            f.write(chunk)


def refused(args, capsys) -> str:
    assert main(["run", "--no-plots", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("cosim: error: "), err
    return err


def refused_alone(ssp: Path, tmp_path: Path, tmpdir: Path, capsys, *extra) -> str:
    """Refused with one line; the output folder's old file unchanged, no temporary folder left."""
    out = tmp_path / "out"
    out.mkdir(exist_ok=True)
    (out / "results.csv").write_text("previous\n")
    err = refused(["--ssp", str(ssp), "-o", str(out), *extra], capsys)
    assert (out / "results.csv").read_text() == "previous\n"
    assert sorted(p.name for p in out.iterdir()) == ["results.csv"]
    assert list(tmpdir.iterdir()) == []
    return err


def test_a_zip_bomb_is_refused_without_inflating_it(fmus, tmp_path, tmpdir_of_run, capsys):
    ssp = write_ssp(tmp_path / "bomb.ssp", fmus, [COUNTER, FEED1, FEED2], CHAIN)
    add_zeros(ssp, "resources/data.bin")
    assert ssp.stat().st_size < BOMB_BYTES / 100  # small on disk
    info = zipfile.ZipFile(ssp).getinfo("resources/data.bin")
    assert info.file_size == BOMB_BYTES and info.file_size / info.compress_size > SSP_LIMITS.ratio
    tracemalloc.start()
    try:
        err = refused_alone(ssp, tmp_path, tmpdir_of_run, capsys)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert "member resources/data.bin: compressed" in err and "a zip bomb?" in err, err
    assert peak < BOMB_BYTES / 16, peak


def test_a_zip_bomb_inside_a_components_fmu_is_refused(fmus, tmp_path, tmpdir_of_run, capsys):
    """The FMU (a small member of the package) holds the bomb: refused when it is unpacked."""
    fmu = tmp_path / "feedthrough.fmu"
    fmu.write_bytes(fmus["feedthrough"].read_bytes())
    add_zeros(fmu, "resources/table.bin")
    ssp = write_ssp(tmp_path / "inner.ssp", fmus, [COUNTER, FEED1, FEED2], CHAIN, fmu_files={"feedthrough": fmu})
    err = refused_alone(ssp, tmp_path, tmpdir_of_run, capsys)
    assert "member resources/table.bin: compressed" in err and "a zip bomb?" in err, err


@pytest.mark.parametrize(
    "member, why",
    [
        ("../../escaped.txt", "'..' in its path"),
        ("/tmp/escaped.txt", "an absolute path"),
        ("resources\\..\\..\\escaped.txt", "a backslash"),
    ],
)
def test_a_member_path_leaving_the_package_is_refused(member, why, fmus, tmp_path, tmpdir_of_run, capsys):
    ssp = write_ssp(tmp_path / "evil.ssp", fmus, [COUNTER, FEED1, FEED2], CHAIN)
    with zipfile.ZipFile(ssp, "a") as z:
        z.writestr(zipfile.ZipInfo(member), b"outside")
    err = refused_alone(ssp, tmp_path, tmpdir_of_run, capsys)
    assert f"member {member!r} is refused: {why}" in err, err
    assert not (tmp_path / "escaped.txt").exists() and not Path("/tmp/escaped.txt").exists()


def test_too_many_members_are_refused(fmus, tmp_path, tmpdir_of_run, capsys):
    ssp = write_ssp(tmp_path / "many.ssp", fmus, [COUNTER, FEED1, FEED2], CHAIN)
    with zipfile.ZipFile(ssp, "a") as z:
        for i in range(LIMITS.members):
            z.writestr(f"resources/n{i}", b"")
    n = LIMITS.members + 3  # the SSD and the two FMUs
    err = refused_alone(ssp, tmp_path, tmpdir_of_run, capsys)
    assert f"{n} members, more than the limit of {LIMITS.members}" in err, err


def test_too_many_components_are_refused_before_any_fmu_is_unpacked(fmus, tmp_path, tmpdir_of_run, capsys):
    comps = [(f"c{i}", "counter", COUNTER[2]) for i in range(MAX_COMPONENTS + 1)]
    ssp = write_ssp(tmp_path / "wide.ssp", fmus, comps, [])
    err = refused_alone(ssp, tmp_path, tmpdir_of_run, capsys)
    assert f"more than {MAX_COMPONENTS} components" in err, err


@pytest.mark.parametrize("where", ["ssd", "cli"])
def test_a_step_count_beyond_the_limit_is_refused(where, fmus, tmp_path, tmpdir_of_run, capsys):
    """baseStepSize = 1e-300 (or --macro-step 1e-300) over 0.5 s: 5e299 steps would never end."""
    ssp = write_ssp(
        tmp_path / "tiny.ssp", fmus, [COUNTER, FEED1, FEED2], CHAIN, step=1e-300 if where == "ssd" else 0.01
    )
    extra = ("--macro-step", "1e-300") if where == "cli" else ()
    err = refused_alone(ssp, tmp_path, tmpdir_of_run, capsys, *extra)
    assert "in macro steps of 1e-300 s is 5e+299 steps, more than the limit of 1e+07" in err, err
    # the limit itself runs: duration / step = MAX_STEPS exactly is allowed (checked without running it)
    from cosim.fmi.package import step_count

    assert step_count(1.0, 1.0 / MAX_STEPS, "x") == MAX_STEPS


# ---- SIGTERM ----------------------------------------------------------------------------


def processes_with(marker: str) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                if marker in (entry / "cmdline").read_bytes().decode(errors="replace"):
                    found.append(int(entry.name))
            except OSError:
                pass
    return found


@pytest.mark.parametrize("kind", ["ours in process", "foreign in a worker"])
def test_sigterm_leaves_no_temporary_folder_and_no_worker(kind, fmus, tmp_path):
    if kind == "ours in process":  # a long run of our own FMUs
        ssp = write_ssp(tmp_path / "long.ssp", fmus, [COUNTER, FEED1, FEED2], CHAIN, stop=1e4, step=1e-3)
        unpacked = 3  # FMU folders, one per component (all in process)
    else:  # a foreign FMU hanging in fmi2DoStep, its worker waited on
        faulty = build_faulty_fmu(tmp_path / "faulty")
        wheel = ("wheel", "faulty", [("u", "input", "Real", None), ("x", "output", "Real", None)])
        ssp = write_ssp(
            tmp_path / "hang.ssp",
            {**fmus, "faulty": faulty},
            [COUNTER, wheel],
            [],
            parameters={"wheel": {"fault": 4.0, "faultTime": 0.05}},
            stop=1.0,
            step=1e-3,
        )
        unpacked = 2  # the counter in process, the wheel in its worker
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp), "HYDROCOSIM_FMU_TIMEOUT": "600"}
    env.pop("HYDROCOSIM_ISOLATE", None)
    proc = subprocess.Popen(
        [str(COSIM), "run", "--ssp", str(ssp), "-o", str(tmp_path / "out"), "--no-plots"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if sum(p.name.startswith("hydrocosim-fmu-") for p in tmp.iterdir()) >= unpacked:
                break
            time.sleep(0.05)
        time.sleep(0.5)  # in the stepping loop
        assert proc.poll() is None, proc.communicate(timeout=30)
        assert any(p.name.startswith("hydrocosim-ssp-import-") for p in tmp.iterdir())
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGTERM, (proc.returncode, err)
    assert list(tmp.iterdir()) == []
    assert processes_with(str(tmp)) == []
    assert "Traceback" not in err


def test_an_fmu_whose_members_collide_is_refused(tmp_path, tmpdir_of_run):
    """A member that is a file and the folder of another member: one message, nothing left."""
    from cosim.errors import CosimError
    from cosim.fmi.worker import open_slave

    fmu = tmp_path / "clash.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr(
            "modelDescription.xml",
            '<fmiModelDescription fmiVersion="2.0" modelName="clash" guid="g">'
            '<CoSimulation modelIdentifier="clash"/><ModelVariables/><ModelStructure/>'
            "</fmiModelDescription>",
        )
        z.writestr("binaries", b"a file")
        z.writestr("binaries/linux64/clash.so", b"")
    with pytest.raises(
        CosimError,
        match=r"member binaries/linux64/clash.so cannot be unpacked \(.*a file and "
        r"a folder of the same name\?\)",
    ):
        open_slave(fmu, "clash")
    assert list(tmpdir_of_run.iterdir()) == []
