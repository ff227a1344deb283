"""The in-process slave of any FMU the master imports, chosen by its fmiVersion and interface."""

from __future__ import annotations

from pathlib import Path

from cosim.fmi.me_slave import Me3Slave, MeSlave
from cosim.fmi.slave import FmuSlave
from cosim.fmi.slave3 import Fmu3Slave, is_fmi3


def make_slave(path: str | Path, instance_name: str = "hydraulics", unzipped: Path | None = None):
    """The in-process slave of an FMU by its fmiVersion and interface: Fmu3Slave for 3.0, MeSlave
    for an FMI 2.0 FMU that offers only Model Exchange, else FmuSlave."""
    if is_fmi3(path):
        if offers_only_model_exchange(path):
            return Me3Slave(path, instance_name=instance_name, unzipped=unzipped)
        return Fmu3Slave(path, instance_name=instance_name, unzipped=unzipped)
    if offers_only_model_exchange(path):
        return MeSlave(path, instance_name=instance_name, unzipped=unzipped)
    return FmuSlave(path, instance_name=instance_name, unzipped=unzipped)


def offers_only_model_exchange(path: str | Path) -> bool:
    """An FMI 2.0 or 3.0 FMU with Model Exchange and no Co-Simulation (False where it cannot be
    read: the slave's own checks then say why)."""
    from fmpy import read_model_description

    try:
        md = read_model_description(str(path), validate=False)
    except Exception:
        return False
    return md.coSimulation is None and md.modelExchange is not None
