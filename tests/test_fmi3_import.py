"""FMI 3.0 Co-Simulation FMUs in the master (cosim/fmi/slave3.py), mixed with FMI 2.0 ones.

An FMI 3.0 FMU of ours and its FMI 2.0 twin are built from the same table and the same C
(tests/test_fmu3.py checks them in fmpy), so given the same values at the same steps they
must give the same rows: the crane and the excavator with their FMI 3.0 hydraulics, the
crane's PI controller as an FMI 3.0 member of a system, the crane's mechanics as an FMI 3.0
engine, an SSP package with an FMI 3.0 member — each against the all-FMI 2.0 run. FMI 3.0
Co-Simulation has no input derivatives, so where the FMI 2.0 twin would take them
(gauss-seidel with canInterpolateInputs) the FMI 2.0 run is made without them. Then the
FMU state round trip, the worker process, the compiled loop, and the refusals by name.
"""

from __future__ import annotations

import re
import shutil
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.errors import CosimError
from cosim.fmi.slave import FmuSlave
from cosim.fmi.slave3 import Fmu3Slave
from cosim.fmi.worker import open_slave
from cosim.machine.inputs import step_input
from fmu_build.build import StepWarning, build_fmu
from fmu_build.mechanics import build_mechanics_fmu

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
LIFT = step_input("lift.u", 10.0, 0.05)


def _build(tmp_path_factory, key, version):
    folder = tmp_path_factory.mktemp(f"{key}{version}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StepWarning)
        if key == "mechanics":
            return build_mechanics_fmu(MODELS / "jib_crane.toml", folder, fmi_version=version)
        model = {
            "jib": "jib-hydraulics",
            "excavator": "excavator-hydraulics",
            "pi": MODELS / "controllers" / "lift_pi.toml",
        }[key]
        return build_fmu(model, folder, fmi_version=version)


@pytest.fixture(scope="module")
def twins(tmp_path_factory):
    """key -> {2: FMI 2.0 FMU, 3: FMI 3.0 FMU}, each built once for the module."""
    return {key: {v: _build(tmp_path_factory, key, v) for v in (2, 3)} for key in ("jib", "pi", "mechanics")}


@pytest.fixture(scope="module")
def excavator(tmp_path_factory):
    return {v: _build(tmp_path_factory, "excavator", v) for v in (2, 3)}


def _same_rows(a, b, rtol=1e-9):
    """Equal to rounding, column by column on the column's scale; and the machine moved."""
    assert a.columns == b.columns and a.data.shape == b.data.shape
    scale = np.maximum(np.max(np.abs(a.data), axis=0), 1e-12)
    worst = np.max(np.abs(a.data - b.data) / scale, axis=0)
    assert np.max(worst) <= rtol, dict(zip(a.columns, worst))


def _run(fmu, model=None, **kw):
    kw.setdefault("duration", 0.3)
    return cosim.run_cosim(model, fmu=fmu, plots=False, progress=False, **kw)


@pytest.fixture
def no_fmi2_interpolation(monkeypatch):
    """The FMI 2.0 twin without input derivatives, which FMI 3.0 Co-Simulation has not."""
    monkeypatch.setattr(FmuSlave, "can_interpolate_inputs", property(lambda self: False))


# ---- the crane and the excavator with FMI 3.0 hydraulics ----------------------------------------


@pytest.mark.parametrize("scheme", ["jacobi", "jacobi+1", "gauss-seidel", "gauss-seidel/hold+2"])
def test_the_crane_with_fmi3_hydraulics_gives_the_fmi2_rows(twins, scheme, no_fmi2_interpolation):
    """+1, +2: corrections, which roll the FMU back (fmi3GetFMUState/fmi3SetFMUState) every step."""
    fmi2 = _run(twins["jib"][2], inputs=LIFT, scheme=scheme, loop="python")
    fmi3 = _run(twins["jib"][3], inputs=LIFT, scheme=scheme, loop="python")
    assert fmi3.summary["loop"] == "python"
    _same_rows(fmi2, fmi3)
    assert np.ptp(fmi3["lift_joint"]) > 1e-4 and np.ptp(fmi3["lift.pA"]) > 1e5  # it moved


def test_the_excavator_with_fmi3_hydraulics_gives_the_fmi2_rows(excavator):
    inputs = {"boom_valve.u": cosim.Step(5.0, 0.02), "slew_valve.u": cosim.Step(4.0, 0.03)}
    runs = [
        _run(excavator[v], MODELS / "excavator.toml", inputs=inputs, scheme="jacobi", loop="python", duration=0.2)
        for v in (2, 3)
    ]
    _same_rows(*runs)
    assert np.ptp(runs[1]["boom_A.p"]) > 1e5 and np.ptp(runs[1]["slew_joint"]) > 1e-5


@pytest.mark.parametrize("scheme", ["jacobi", "gauss-seidel", "jacobi/hold+2"])
def test_the_compiled_loop_steps_an_fmi3_fmu_as_the_python_loop(twins, scheme):
    """Through the shim (cosim/fmi/fmi3_shim.c) the compiled loop makes the Python loop's calls: bit for bit."""
    inputs = cosim.Commands({"lift.u": cosim.Sine(8.0, 5.0), "tilt.u": cosim.Step(-6.0, 0.1)})
    auto = _run(twins["jib"][3], inputs=inputs, scheme=scheme, duration=0.5)
    python = _run(twins["jib"][3], inputs=inputs, scheme=scheme, duration=0.5, loop="python")
    assert auto.summary["loop"] == "compiled" and python.summary["loop"] == "python"
    np.testing.assert_array_equal(auto.data, python.data)
    assert np.ptp(auto["lift_joint"]) > 1e-4


def test_in_a_worker_process_it_gives_the_in_process_rows(twins, monkeypatch):
    here = _run(twins["jib"][3], inputs=LIFT, scheme="jacobi+1", duration=0.1)
    monkeypatch.setenv("HYDROCOSIM_ISOLATE", "always")
    with open_slave(twins["jib"][3]) as slave:
        assert type(slave).__name__ == "WorkerSlave" and slave.fmi_version == "3.0"
    there = _run(twins["jib"][3], inputs=LIFT, scheme="jacobi+1", duration=0.1)
    np.testing.assert_array_equal(here.data, there.data)


def test_the_command_line_runs_an_fmi3_fmu(twins, tmp_path):
    from cosim.cli.main import main

    code = main(
        [
            "run",
            "--fmu",
            str(twins["jib"][3]),
            "--duration",
            "0.05",
            "-o",
            str(tmp_path / "out"),
            "--no-progress",
            "--no-plots",
        ]
    )
    assert code == 0 and (tmp_path / "out" / "results.csv").is_file()


# ---- rollback ------------------------------------------------------------------------------------


def test_a_restored_fmu_state_repeats_the_steps_bit_for_bit(twins):
    with Fmu3Slave(twins["jib"][3]) as s:
        assert s.can_rollback
        s.bind(["lift.x", "lift.v", "lift.u"], ["lift.F", "lift.pA", "supply.p"])
        s.inputs[:] = 0.25, 0.01, 6.0
        s.initialize(0.0)
        t, h = 0.0, 1e-3
        for _ in range(20):
            s.set_inputs()
            s.do_step(t, h)
            t += h
        s.save_state(0)
        s.save_state(1)

        def ten_steps(t):
            rows = []
            for k in range(10):
                s.inputs[0] = 0.25 + 0.01 * (t + k * h)
                s.set_inputs()
                s.do_step(t + k * h, h)
                s.get_outputs()
                rows.append(s.outputs.copy())
            return np.array(rows)

        first = ten_steps(t)
        s.restore_state(0)
        again = ten_steps(t)
        s.restore_state(1)
        third = ten_steps(t)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, third)
    assert np.ptp(first[:, 1]) > 0  # the pressure moved over the steps


# ---- systems of FMUs, mechanics FMUs, SSP --------------------------------------------------------


def _pi_machine(tmp_path, controller: Path) -> Path:
    """models/jib_crane_pi.toml with its controller taken from the file ``controller``."""
    shutil.copy(controller, tmp_path / controller.name)
    text = (MODELS / "jib_crane_pi.toml").read_text()
    assert 'fmu = "controllers/lift_pi.toml"' in text
    model = tmp_path / "crane_pi.toml"
    model.write_text(text.replace('fmu = "controllers/lift_pi.toml"', f'fmu = "{controller.name}"'))
    return model


@pytest.mark.parametrize("hydraulics, controller", [(2, 3), (3, 3), (3, 2)])
def test_a_system_mixing_fmi3_and_fmi2_fmus_gives_the_all_fmi2_rows(
    twins, tmp_path, hydraulics, controller, no_fmi2_interpolation
):
    def run(h, c):
        folder = tmp_path / f"{h}{c}"
        folder.mkdir(exist_ok=True)
        return _run(twins["jib"][h], _pi_machine(folder, twins["pi"][c]), duration=0.5, scheme="gauss-seidel")

    reference, mixed = run(2, 2), run(hydraulics, controller)
    _same_rows(reference, mixed)
    u = mixed["controller.u"]
    assert np.max(np.abs(u)) > 1.0 and np.ptp(mixed["lift_joint"]) > 1e-4  # the controller drove the lift


def test_an_fmi3_mechanics_fmu_runs_with_fmi2_hydraulics_as_its_fmi2_twin(twins):
    from cosim.api import as_commands, load_machine
    from cosim.machine.mechanics import make_mechanics
    from cosim.multibody import Simulator
    from cosim.stepping.master import CoSimulation

    model, binding, _ = load_machine(None)
    commands = as_commands(LIFT, binding)

    def run(version):
        mechanics = make_mechanics(model, "fmu", fmu=twins["mechanics"][version], simulator=Simulator(model))
        try:
            assert getattr(mechanics.slave, "fmi_version", "2.0") == f"{version}.0"
            with FmuSlave(twins["jib"][2]) as slave:
                cs = CoSimulation(model, binding, slave, simulator=mechanics)
                cs.start()
                return cs.run(commands, 0.3, 1e-3, "jacobi/extrapolate", loop="auto")
        finally:
            mechanics.close()

    fmi2, fmi3 = run(2), run(3)
    _same_rows(fmi2, fmi3)
    assert np.ptp(fmi3["lift_joint"]) > 1e-4


def _swap_member(package: Path, member: str, fmu: Path, out: Path) -> Path:
    with zipfile.ZipFile(package) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        assert member in src.namelist()
        for item in src.infolist():
            dst.writestr(item, fmu.read_bytes() if item.filename == member else src.read(item))
    return out


def test_an_ssp_with_fmi3_members_runs_as_the_fmi2_package(twins, tmp_path):
    """The crane exported with FMI 2.0 FMUs, then each member swapped in turn for its FMI 3.0
    twin (the package names no GUID): the system gives the same signals."""
    from cosim.fmi.ssp import export_ssp
    from cosim.fmi.ssp_import import run_ssp

    exported = export_ssp(
        MODELS / "jib_crane.toml",
        tmp_path / "crane.ssp",
        fmu=twins["jib"][2],
        mechanics_fmu=twins["mechanics"][2],
        inputs={"lift.u": cosim.Step(5.0, 0.0)},
        duration=0.2,
        macro_step=1e-3,
    )
    reference = run_ssp(exported.path, tmp_path / "r2", scheme="jacobi").data
    members = {
        "resources/jib_hydraulics.fmu": twins["jib"][3],
        "resources/jib_crane_mechanics.fmu": twins["mechanics"][3],
    }
    for i, (member, fmu) in enumerate(members.items()):
        mixed = _swap_member(exported.path, member, fmu, tmp_path / f"mixed{i}.ssp")
        d = run_ssp(mixed, tmp_path / f"r{i}", scheme="jacobi").data
        assert d.keys() == reference.keys()
        for name in reference:
            scale = max(np.max(np.abs(reference[name])), 1e-12)
            assert np.max(np.abs(d[name] - reference[name])) / scale <= 1e-9, (member, name)
    assert reference["mechanics.lift_joint"][-1] > 1e-4


# ---- refusals --------------------------------------------------------------------------------------

EDITS = {
    "array": (
        "</ModelVariables>",
        '<Float64 name="gains" valueReference="90001" causality="parameter" '
        'variability="fixed" start="1 2 3"><Dimension start="3"/></Float64></ModelVariables>',
        r"'gains' is an array variable; this master imports FMI 3.0 FMUs with scalar",
    ),
    "clock": (
        "</ModelVariables>",
        '<Clock name="tick" valueReference="90002" causality="input" '
        'intervalVariability="triggered"/></ModelVariables>',
        r"'tick' is a clock",
    ),
    "binary": (
        "</ModelVariables>",
        '<Binary name="blob" valueReference="90003" causality="parameter" variability="fixed"/></ModelVariables>',
        r"'blob' is a Binary variable",
    ),
    "scheduled execution only": (
        None,
        None,
        r"an FMI 3.0 FMU without Co-Simulation or Model Exchange \(it offers scheduled execution\)",
    ),
}


def _without_co_simulation(text: str) -> str:
    stripped = re.sub(r"<CoSimulation\b[^>]*?(/>|>.*?</CoSimulation>)", "", text, flags=re.S)
    assert stripped != text
    return stripped


def _scheduled_execution_only(text: str) -> str:
    """Both interfaces replaced by Scheduled Execution (same model identifier)."""
    identifier = re.search(r'<ModelExchange\b[^>]*modelIdentifier="([^"]+)"', text).group(1)
    text = re.sub(r"<ModelExchange\b[^>]*?(/>|>.*?</ModelExchange>)", "", _without_co_simulation(text), flags=re.S)
    return text.replace("<ModelVariables>", f'<ScheduledExecution modelIdentifier="{identifier}"/><ModelVariables>', 1)


def _edited(fmu: Path, out: Path, case: str) -> Path:
    old, new, _ = EDITS[case]
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                text = _scheduled_execution_only(text) if old is None else text.replace(old, new)
                data = text.encode()
            dst.writestr(item, data)
    return out


@pytest.mark.parametrize("case", EDITS)
def test_what_is_not_imported_is_refused_by_name(twins, tmp_path, case, monkeypatch, capsys):
    from cosim.cli.main import main

    bad = _edited(twins["pi"][3], tmp_path / "bad.fmu", case)
    for isolate in ("never", "always"):
        monkeypatch.setenv("HYDROCOSIM_ISOLATE", isolate)
        with pytest.raises(CosimError, match=EDITS[case][2]):
            open_slave(bad)
    out = tmp_path / "out"
    code = main(["run", "--fmu", str(bad), "--duration", "0.01", "-o", str(out), "--no-progress", "--no-plots"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and "bad.fmu" in err
    assert not out.exists()  # refused before anything was written


def test_an_fmi1_fmu_is_refused_naming_the_versions(twins, tmp_path):
    with zipfile.ZipFile(twins["pi"][2]) as src, zipfile.ZipFile(tmp_path / "old.fmu", "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'fmiVersion="2.0"', b'fmiVersion="1.0"')
            dst.writestr(item, data)
    with pytest.raises(
        CosimError, match=r"an FMI 1.0 FMU; this master imports FMI 2.0 and 3.0 \(Co-Simulation, or Model Exchange"
    ):
        open_slave(tmp_path / "old.fmu")


@pytest.mark.parametrize("isolate", ["never", "always"])
def test_an_fmi3_integer_output_in_an_ssp_system_is_its_fmi2_twins(build_fmu_factory, tmp_path, monkeypatch, isolate):
    """The counter of tests/test_ssp_import.py (a Real and an Integer output) as an FMI 3.0
    member of the chain with FMI 2.0 feedthroughs, in process and in a worker."""
    from test_ssp_import import CHAIN, COUNTER, FEED1, FEED2, SLOPE, write_ssp

    from cosim.fmi.ssp_import import run_ssp

    counter = Path(__file__).parent / "models_ssp" / "counter" / "counter.toml"
    fmus = {
        "counter": build_fmu_factory(counter),
        "feedthrough": build_fmu_factory(Path(__file__).parent / "models_ssp" / "feedthrough" / "feedthrough.toml"),
    }
    counter3 = build_fmu(counter, tmp_path / "c3", fmi_version=3)
    monkeypatch.setenv("HYDROCOSIM_ISOLATE", isolate)
    runs = []
    for key, files in (("2", None), ("3", {"counter": counter3})):
        package = write_ssp(
            tmp_path / f"chain{key}.ssp",
            fmus,
            [COUNTER, FEED1, FEED2],
            CHAIN,
            parameters={"counter": {"slope": SLOPE}},
            fmu_files=files,
        )
        runs.append(run_ssp(package, tmp_path / f"out{key}", scheme="jacobi").data)
    assert runs[0].keys() == runs[1].keys()
    for name in runs[0]:
        np.testing.assert_array_equal(runs[0][name], runs[1][name], err_msg=name)
    assert runs[1]["counter.n"][-1] > 0 and runs[1]["feed2.y"][-1] > 0


def test_float32_variables_are_exchanged_through_buffers_of_their_type():
    """The Float32 path of the exchange (none of our FMUs has Float32 variables): each type
    goes to its own FMI 3.0 call with its value references and values in its own C type."""
    import ctypes
    from types import SimpleNamespace

    from cosim.fmi.slave3 import _ARRAY_CALL, _Exchange

    seen = {}

    def call(kind, ctype, answer):
        def f(component, vr, n, values, n_values):
            refs = list((ctypes.c_uint32 * n).from_address(vr))
            buf = (ctype * n_values).from_address(values)
            seen[kind] = (refs, list(buf))
            for i in range(n_values):
                buf[i] = answer(refs[i])
            return 0

        return _ARRAY_CALL(f)

    calls = {
        "Float64": call("Float64", ctypes.c_double, lambda r: r + 0.1),
        "Float32": call("Float32", ctypes.c_float, lambda r: r + 0.5),
    }
    variables = [SimpleNamespace(name=n, valueReference=r) for n, r in (("a", 7), ("b", 3), ("c", 9))]
    types = {"a": "Float64", "b": "Float32", "c": "Float64"}
    out = _Exchange(0, variables, types, calls)
    assert out.direct is None
    assert out.receive() == 0
    assert seen["Float64"][0] == [7, 9] and seen["Float32"][0] == [3]
    np.testing.assert_array_equal(out.values, [7.1, 3.5, 9.1])  # 3.5 is exact in single precision
    out.values[:] = 1.25, 2.5, 3.75
    assert out.send() == 0
    assert seen["Float64"][1] == [1.25, 3.75] and seen["Float32"][1] == [2.5]


def _model_exchange_only(fmu: Path, folder: Path) -> Path:
    """A copy of the FMU with its CoSimulation element removed: an FMI 3.0 FMU that offers
    Model Exchange only (as some tools export)."""
    out = folder / f"{fmu.stem}_me_only.fmu"
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = _without_co_simulation(data.decode()).encode()
            dst.writestr(item, data)
    return out


def test_an_fmi3_model_exchange_only_hydraulics_fmu_runs_the_crane_as_its_cs_twin(twins, tmp_path):
    from cosim.fmi.slaves import make_slave

    me_only = _model_exchange_only(twins["jib"][3], tmp_path)
    with make_slave(me_only, "h") as s:
        assert type(s).__name__ == "Me3Slave" and not s.compiled_exchange
    step = {"lift.u": cosim.Step(10.0, 0.05), "tilt.u": cosim.Step(-5.0, 0.1)}
    cs, me = _run(twins["jib"][3], inputs=step), _run(me_only, inputs=step)
    assert cs.error is None and me.error is None
    # the FMU's own RK4 sub-steps against CVODE at a tight tolerance: the same machine to the
    # discretization error of the sub-steps, far below the pressures' range
    for name in ("lift.pA", "lift.pB", "tilt.pA", "lift_joint"):
        scale = np.ptp(cs[name]) + 1e-12
        assert np.max(np.abs(me[name] - cs[name])) < 1e-3 * scale, name
