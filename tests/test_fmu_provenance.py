"""Which FMUs run in the master's process: the files this user's fmu-build wrote (by their
bytes), not an FMU that only says "hydrocosim" in its generationTool."""

from __future__ import annotations

import shutil
import zipfile

from cosim.fmi.worker import WorkerSlave, built_by_hydrocosim, open_slave
from fmu_build.provenance import was_built_here


def _rezip_with(src, dst, replace: tuple[bytes, bytes] | None = None, extra: str | None = None):
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as b:
        for info in a.infolist():
            data = a.read(info)
            if replace and info.filename == "modelDescription.xml":
                data = data.replace(*replace)
            b.writestr(info, data)
        if extra:
            b.writestr(extra, b"x")


def test_an_fmu_fmu_build_wrote_is_ours_and_a_changed_copy_is_not(jib_fmu, tmp_path, monkeypatch):
    monkeypatch.delenv("HYDROCOSIM_ISOLATE", raising=False)
    assert was_built_here(jib_fmu) and built_by_hydrocosim(jib_fmu)
    copy = tmp_path / "copy.fmu"
    shutil.copyfile(jib_fmu, copy)
    assert built_by_hydrocosim(copy)  # the same bytes, wherever they lie
    tampered = tmp_path / "tampered.fmu"
    _rezip_with(jib_fmu, tampered, extra="resources/added.txt")
    assert not was_built_here(tampered) and not built_by_hydrocosim(tampered)
    slave = open_slave(tampered)
    try:
        assert isinstance(slave, WorkerSlave)
    finally:
        slave.close()


def test_claiming_hydrocosim_in_the_generation_tool_does_not_make_an_fmu_ours(jib_fmu, tmp_path):
    with zipfile.ZipFile(jib_fmu) as a:
        text = a.read("modelDescription.xml")
    assert b'generationTool="hydrocosim' in text
    spoof = tmp_path / "spoof.fmu"
    _rezip_with(jib_fmu, spoof, replace=(b'generationTool="hydrocosim fmu-build"', b'generationTool="hydrocosim"'))
    assert not built_by_hydrocosim(spoof)
