"""The FMU cache of `cosim run`: reuse while the sources are unchanged, rebuild when one changes."""
import shutil
from pathlib import Path

from cosim.fmu_cache import ensure_fmu, fmu_fingerprint

AIR_SPRING = Path(__file__).parent / "models_cosim" / "air_spring"


def test_cached_fmu_is_reused_and_rebuilt_when_a_source_changes(tmp_path):
    src = tmp_path / "air_spring"
    shutil.copytree(AIR_SPRING, src)
    table = src / "air_spring.toml"
    first = ensure_fmu(table, folder=tmp_path / "cache")
    assert first.is_file()
    mtime = first.stat().st_mtime_ns
    assert ensure_fmu(table, folder=tmp_path / "cache") == first and first.stat().st_mtime_ns == mtime
    # a different start value is a different FMU
    assert fmu_fingerprint(table, None, {"ram.area": 3e-3})[0] != fmu_fingerprint(table, None, None)[0]
    # edit the C code: new fingerprint, new file
    c = src / "air_spring.c"
    c.write_text(c.read_text() + "\n/* edited */\n")
    second = ensure_fmu(table, folder=tmp_path / "cache")
    assert second != first and second.is_file()
