"""`cosim study STUDY.toml`: a general parameter study on Dask, resumable.

A study file names the machine, its FMU, the input signals, the **factors** (FMU
parameters, ``preset``, the first input's ``amplitude``/``frequency``, ``macro_step``,
``scheme``) as lists or ranges, a design (the full grid, or a Latin hypercube / Sobol
sample from scipy.stats.qmc) and the **responses** computed per case. Each case is one
Dask task that runs ``run_cosim`` in a worker process; one CSV table in the study folder
gets one row per case as cases finish, and a rerun skips the cases already in it.
Schema and behaviour: docs/study.md.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import sys
import time
import typing
from dataclasses import dataclass, field, replace
from pathlib import Path

from cosim.errors import CosimError
from cosim.machine.limits import MAX_DURATION
from cosim.output.results import NoRoomError, is_no_room, no_room_error
from fmu_build import schema

from .limits import DEFAULT_CASE_TIMEOUT, MAX_CASES  # noqa: F401  (public here too)
from .responses import RESPONSE_KINDS, STEP_KINDS, response_unit  # noqa: F401  (public here too)
from .schema import Range, StudyFile

RESPONSE_KEYS = ("name", "signal", "kind", "window", "frequency", "step_time", "band", "pressure", "return_pressure")
SPECIAL_FACTORS = ("preset", "amplitude", "frequency", "macro_step", "scheme")
TABLE = "cases.csv"
FIXED = "study.json"
BASE_COLUMNS = ("case", "status", "stopped_at", "message", "wall_time_s", "worker")
MAX_STEPS = 10**8  # macro steps per case (its time grid and rows are built in memory)
CLOSE_TIMEOUT = 60.0  # s: the most a study waits for its Dask client and local cluster to stop
CASE_STARTED = "cosim-case-started"  # the event a worker logs as it starts a case (run_case)


@dataclass
class Study:
    """A checked study file: the fixed run settings, the cases (one dict of factor values each), the responses."""

    source: Path
    model: str | None
    fmu: str | None
    preset: str | None
    inputs: list[str]
    duration: float
    macro_step: float | None
    scheme: str | None
    factors: dict[str, list]  # name → values (grid) or {start, stop} (sample)
    design: dict
    responses: list[dict]
    cases: list[dict] = field(default_factory=list)
    case_folders: bool = False  # each case's results.csv, summary.json, case.json in DIR/cases/KEY
    fmus: dict | None = None  # preset → FMU file (the API's sweeps); else built per preset
    commands: str | None = None  # the study's CSV of valve commands (its resolved path)
    command_tables: dict | None = None  # its columns, read once: valve → (times, values), shipped to the workers
    folder_name: object = None  # factors → a case folder's name (the sweeps'); default cases/KEY

    def fixed(self) -> dict:
        """What must not change between a study folder's runs (the table's meaning and columns)."""
        return dict(
            model=self.model,
            fmu=self.fmu,
            preset=self.preset,
            inputs=self.inputs,
            commands=self.commands,
            duration=self.duration,
            macro_step=self.macro_step,
            scheme=self.scheme,
            factors=list(self.factors),
            responses=self.responses,
        )

    def signals(self) -> list[str]:
        """The FMU outputs the responses read, recorded in every case besides the binding's."""
        names = []
        for r in self.responses:
            names += [r["signal"]] + [r[k] for k in ("pressure", "return_pressure") if isinstance(r.get(k), str)]
        return list(dict.fromkeys(names))

    def columns(self) -> list[str]:
        return ["case", *self.factors, *(r["name"] for r in self.responses), *BASE_COLUMNS[1:]]


def _err(source, message: str) -> CosimError:
    return CosimError(f"{source}: {message}")


def _fail(src, key: str, what: str, allowed: str | None = None) -> typing.NoReturn:
    schema.fail(src, key, what, allowed, error=CosimError)


def _factors(src, given: dict, sample: str) -> dict:
    """NAME → a list of values (numbers, or names for preset and scheme) or a range {start, stop, num}."""
    factors: dict = {}
    for name, spec in given.items():
        key = f"factors.{schema.key_path([name])}"
        names_only = name in ("preset", "scheme")
        if isinstance(spec, Range):
            if names_only:
                _fail(src, key, "a range of names", "a list of names")
            if sample == "grid" and spec.num is None:
                _fail(src, key, "a range in a grid needs 'num'", "{start, stop, num}")
            factors[name] = {"start": spec.start, "stop": spec.stop, "num": spec.num}
            continue
        if sample != "grid":
            _fail(src, key, f"a {sample} sample draws from ranges only", "{start, stop}")
        for n, v in enumerate(spec):
            if isinstance(v, str) != names_only:
                _fail(
                    src,
                    f"{key}[{n}]",
                    f"{v!r} is not a {'name' if names_only else 'number'}",
                    "names" if names_only else "finite numbers",
                )
            if name == "scheme":
                _check_scheme(src, f"{key}[{n}]", v)
            if name in ("macro_step", "frequency") and v <= 0:
                _fail(src, f"{key}[{n}]", f"{v:g} is not > 0", "> 0")
        factors[name] = list(spec)
    return factors


def _checked_response(src, n: int, r, factors: dict, inputs: list[str]) -> dict:
    """One response as the cases compute it: only the keys its kind uses (the study's identity, study.json,
    stays that of older folders)."""
    key, kind = f"responses[{n}]", r.kind
    name = r.name or f"{kind}_{r.signal}"
    if name in factors or name in BASE_COLUMNS:
        _fail(
            src,
            f"{key}.name",
            f"{name!r} is the name of a factor or a column",
            f"a name other than the factors' and {', '.join(BASE_COLUMNS)}",
        )
    if (
        kind == "amplitude"
        and r.frequency is None
        and "frequency" not in factors
        and not (inputs and "sine" in inputs[0])
    ):
        _fail(
            src,
            key,
            "an amplitude needs a frequency",
            "its own 'frequency', the factor frequency, or a sine as the first input",
        )
    for k, kinds in (
        ("frequency", ("amplitude",)),
        ("step_time", STEP_KINDS),
        ("band", ("settling_time",)),
        ("pressure", ("energy",)),
        ("return_pressure", ("energy",)),
    ):
        if getattr(r, k) is not None and kind not in kinds:
            _fail(
                src,
                f"{key}.{k}",
                f"{k!r} belongs to kind {' / '.join(kinds)}, not {kind!r}",
                f"kind = {' / '.join(kinds)}",
            )
    if kind in STEP_KINDS and r.step_time is None and inputs and "step" not in inputs[0]:
        _fail(
            src,
            f"{key}.step_time",
            f"kind {kind!r} needs the step's time (the first input is {inputs[0]!r})",
            "'step_time', or a step as the first input",
        )
    if kind == "energy" and r.pressure is None:
        _fail(
            src,
            f"{key}.pressure",
            "an energy needs 'pressure'",
            "the signal or FMU parameter (Pa, or the force in N for a rate) that multiplies 'signal'",
        )
    out = {"name": name, "signal": r.signal, "kind": kind, "window": r.window, "frequency": r.frequency}
    if kind in STEP_KINDS:
        out["step_time"] = r.step_time
    if kind == "settling_time":
        out["band"] = 0.05 if r.band is None else r.band
    if kind == "energy":
        ret = 0.0 if r.return_pressure is None else r.return_pressure
        out.update(pressure=r.pressure, return_pressure=ret)
    return out


def load_study(path, max_cases: int = MAX_CASES) -> Study:
    """The checked study of a TOML file; one CosimError naming the file, the key and what is allowed
    (a design of more than ``max_cases`` cases is one, found from its count)."""
    src = Path(path)
    doc = schema.load(src, StudyFile, CosimError, "study file")
    base = src.parent

    def path_of(value: str | None) -> str | None:
        if value is None:
            return None
        p = Path(value).expanduser()
        return str(p if p.is_absolute() else (base / p).resolve())

    inputs = [doc.inputs] if isinstance(doc.inputs, str) else list(doc.inputs)
    from cosim.machine.inputs import parse_signal

    for n, text in enumerate(inputs):
        try:
            parse_signal(text)
        except CosimError as e:
            _fail(src, f"inputs[{n}]", str(e))
    command_tables = None
    if doc.commands is not None:
        from cosim.machine.inputs import read_commands_csv

        try:
            table = read_commands_csv(path_of(doc.commands))
        except CosimError as e:
            _fail(src, "commands", str(e), "a CSV file of valve commands, as `cosim run --input FILE.csv` reads")
        command_tables = {name: (sig.times, sig.values) for name, sig in table.signals.items()}
    if doc.macro_step is not None:
        schema.check_steps(doc.duration, doc.macro_step, src, "macro_step", error=CosimError)
    if doc.scheme is not None:
        _check_scheme(src, "scheme", doc.scheme)
    sample = doc.design.sample
    factors = _factors(src, doc.factors, sample)
    step_values = factors.get("macro_step")
    for n, step in enumerate(step_values if isinstance(step_values, list) else []):
        schema.check_steps(doc.duration, step, src, f"factors.macro_step[{n}]", error=CosimError)
    check_run_bounds(src, doc.duration, doc.macro_step, factors.get("macro_step"))
    if ("amplitude" in factors or "frequency" in factors) and not inputs:
        _fail(
            src,
            "factors",
            "amplitude/frequency vary the first of 'inputs', and there is none",
            "an input signal in 'inputs'",
        )
    if "frequency" in factors and inputs and ":" in inputs[0] and "sine" not in inputs[0]:
        _fail(
            src,
            "factors.frequency",
            "frequency varies the first input, which is not a sine",
            "a sine as the first input",
        )
    responses: list[dict] = []
    for n, r in enumerate(doc.responses):
        responses.append(_checked_response(src, n, r, factors, inputs))
        if responses[-1]["name"] in {x["name"] for x in responses[:-1]}:
            _fail(src, f"responses[{n}].name", f"{responses[-1]['name']!r} is used twice", "a name of its own")
    design = dict(doc.design.model_dump(exclude_unset=True), sample=sample)
    study = Study(
        src,
        path_of(doc.model),
        path_of(doc.fmu),
        doc.preset,
        inputs,
        doc.duration,
        doc.macro_step,
        doc.scheme,
        factors,
        design,
        responses,
        case_folders=doc.case_folders,
        commands=path_of(doc.commands),
        command_tables=command_tables,
    )
    study.cases = _design(study, max_cases)
    return study


def _check_scheme(src, where, text):
    from cosim.stepping.master import Scheme

    try:
        Scheme.parse(text)
    except (CosimError, ValueError) as e:
        _fail(src, where, f"{text!r}: {e}")


def check_run_bounds(source, duration: float, macro_step: float | None, step_factor=None) -> None:
    """A case's simulated time and macro steps in range: 0 < duration ≤ MAX_DURATION, each macro
    step (the fixed one, the factor's values or range ends) in (0, duration], at most MAX_STEPS
    steps. CosimError naming the key and the allowed range (the schema's loader calls it too)."""
    if not 0 < duration <= MAX_DURATION:
        raise _err(source, f"duration = {duration:g}: expected 0 < duration ≤ {MAX_DURATION:g} s")
    steps = [("macro_step", macro_step)] if macro_step is not None else []
    if isinstance(step_factor, dict):
        steps += [(f"[factors] macro_step.{k}", step_factor[k]) for k in ("start", "stop")]
    elif step_factor is not None:
        steps += [("[factors] macro_step", v) for v in step_factor]
    for where, h in steps:
        if not 0 < h <= duration:
            raise _err(source, f"{where} = {h:g}: expected 0 < step ≤ the duration ({duration:g} s)")
        if duration / h > MAX_STEPS:
            raise _err(
                source,
                f"{where} = {h:g}: {duration / h:.3g} steps in the duration of {duration:g} s; "
                f"at most {MAX_STEPS:.0e} steps (a longer step or a shorter duration)",
            )


def case_count(study: Study) -> int:
    """How many cases the design has, computed from its axes or ``n`` (nothing is built)."""
    f, d = study.factors, study.design
    if not f:
        return 1
    if d["sample"] == "grid":
        return math.prod(v["num"] if isinstance(v, dict) else len(v) for v in f.values())
    n = d.get("n")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise _err(study.source, f"[design] n = {n!r}: a {d['sample']} sample needs a whole number of cases ≥ 1")
    return n


def check_case_count(study: Study, limit: int = MAX_CASES) -> int:
    """The case count, or a CosimError naming it and the limit before any case is materialised."""
    n = case_count(study)
    if n > limit:
        if study.design["sample"] == "grid":
            sizes = " × ".join(f"{len(v) if isinstance(v, list) else v['num']} {k}" for k, v in study.factors.items())
            how = f"a grid of {sizes}"
        else:
            how = f"[design] n = {n}"
        raise _err(
            study.source,
            f"{how} is {n:.3g} cases; at most {limit:,} are allowed (--max-cases): fewer "
            f"values or a smaller num per factor, or an lhs/sobol sample of fewer cases",
        )
    return n


def _design(study: Study, max_cases: int = MAX_CASES) -> list[dict]:
    """The cases: every combination (grid) or n points of a seeded LHS/Sobol sample of the ranges."""
    import numpy as np

    src, f, d = study.source, study.factors, study.design
    if not f:
        return [{}]
    check_case_count(study, max_cases)
    if d["sample"] == "grid":
        axes = {
            k: (list(np.linspace(v["start"], v["stop"], v["num"])) if isinstance(v, dict) else v) for k, v in f.items()
        }
        return [
            dict(zip(axes, (float(x) if not isinstance(x, str) else x for x in combo)))
            for combo in itertools.product(*axes.values())
        ]
    n, seed = d.get("n"), d.get("seed")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise _err(src, f"[design] n = {n!r}: a {d['sample']} sample needs a whole number of cases ≥ 1")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise _err(src, f"[design] seed = {seed!r}: expected a whole number")
    from scipy.stats import qmc

    engine = (qmc.LatinHypercube if d["sample"] == "lhs" else qmc.Sobol)(d=len(f), seed=seed)
    import warnings

    with warnings.catch_warnings():  # Sobol prefers powers of two; any n is allowed here
        warnings.simplefilter("ignore", UserWarning)
        unit = engine.random(n)
    lo = [v["start"] for v in f.values()]
    hi = [v["stop"] for v in f.values()]
    pts = (
        qmc.scale(unit, np.minimum(lo, hi), np.maximum(lo, hi))
        if any(a != b for a, b in zip(lo, hi))
        else np.tile(lo, (n, 1))
    )
    return [dict(zip(f, map(float, row))) for row in pts]


def case_key(factors: dict) -> str:
    """A case's identity from its factor values (repr keeps every float bit)."""
    text = json.dumps({k: repr(v) for k, v in sorted(factors.items())})
    return hashlib.sha1(text.encode()).hexdigest()[:12]


# -- one case, in a worker process -------------------------------------------------------------


def run_case(spec: dict, fmu_bytes: bytes | None = None, model_text: str | None = None) -> dict:
    """Run one case (in a Dask worker): the row — factors, responses, status, wall time.
    A failing case is a row with its message, not an exception: it must not be retried.
    ``fmu_bytes`` / ``model_text``: the FMU and model file shipped by the client to workers
    on other machines (written once per worker into its temporary folder)."""
    import socket

    _log_start(spec["key"])
    t0 = time.perf_counter()
    row = {
        "case": spec["key"],
        **spec["factors"],
        "status": "done",
        "stopped_at": "",
        "message": "",
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }
    try:
        if fmu_bytes is not None or model_text is not None:
            spec = _shipped(spec, fmu_bytes, model_text)
        result, commands, data = _simulate(spec)
        if commands is None and any(r["kind"] in STEP_KINDS and r.get("step_time") is None for r in spec["responses"]):
            from cosim.api import default_commands, load_machine  # the model's default input: its step

            commands = default_commands(load_machine(spec["model"])[1])
        err = getattr(result, "error", None)
        if err is not None:
            row.update(status="diverged", stopped_at=getattr(err, "time", ""), message=str(err))
        undefined: dict[str, list[str]] = {}  # reason → the measures it leaves undefined
        for r in spec["responses"]:
            try:
                row[r["name"]] = _response(result, data, r, spec, commands)
            except UndefinedMeasure as u:  # NaN in the table, the reason in the case's message
                row[r["name"]] = math.nan
                undefined.setdefault(str(u), []).append(r["name"])
        if undefined:
            notes = [f"{', '.join(names)} undefined: {reason}" for reason, names in undefined.items()]
            row["message"] = "; ".join(([row["message"]] if row["message"] else []) + notes)
    except Exception as e:  # noqa: BLE001 — any failure is this case's, recorded in its row
        row.update(status="failed", message=f"{type(e).__name__}: {e}" if not isinstance(e, CosimError) else str(e))
        for r in spec["responses"]:
            row.setdefault(r["name"], math.nan)
    row["wall_time_s"] = time.perf_counter() - t0
    folder = spec.get("folder")
    if folder is not None and Path(folder).is_dir():
        (Path(folder) / "case.json").write_text(json.dumps(row, indent=2, default=_json_default) + "\n")
    return row


def _log_start(key: str) -> None:
    """Tell the client this worker starts case ``key`` (its per-case timeout counts from now)."""
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):  # not in a Dask worker (a direct call)
        return
    worker.log_event(CASE_STARTED, {"key": key, "worker": worker.address})


def _json_default(value):
    return float(value) if isinstance(value, (int, float)) else str(value)


def _shipped(spec: dict, fmu_bytes, model_text) -> dict:
    """The spec with the shipped FMU / model file written into this worker's temporary folder
    (named by their content, so each is written once per worker and never half-read)."""
    import tempfile

    folder = Path(tempfile.gettempdir()) / f"hydrocosim-shipped-{os.getuid()}"
    folder.mkdir(exist_ok=True)
    spec = dict(spec)

    def put(data: bytes, suffix: str) -> str:
        path = folder / f"{hashlib.sha256(data).hexdigest()[:20]}{suffix}"
        if not path.exists():
            tmp = path.with_name(f".{path.name}.{os.getpid()}")
            tmp.write_bytes(data)
            os.replace(tmp, path)
        return str(path)

    if fmu_bytes is not None:
        spec["fmu"] = put(fmu_bytes, ".fmu")
    if model_text is not None:
        spec["model"] = put(model_text.encode(), ".toml")
    return spec


def _step_time(commands) -> float | None:
    from cosim.machine.inputs import Step

    for sig in commands.signals.values() if commands is not None else ():
        if isinstance(sig, Step):
            return sig.start_time
    return None


def _simulate(spec: dict):
    """Run the case; (result, its commands — None: the model's default input —, its columns at
    full resolution: name → array)."""
    import numpy as np

    from cosim.api import run_cosim
    from cosim.machine.inputs import Commands, Sine, Table, parse_signal

    f = spec["factors"]
    tables = spec.get("command_tables") or {}
    if spec["inputs"] or tables:
        source = Path(spec["commands"]).name if spec.get("commands") else "commands"
        signals: dict = {name: Table(t, v, source=source) for name, (t, v) in tables.items()}
        signals.update(parse_signal(i) for i in spec["inputs"])
        first = parse_signal(spec["inputs"][0])[0] if spec["inputs"] else None  # what amplitude/frequency vary
        changes = {k: f[k] for k in ("amplitude", "frequency") if k in f and first is not None}
        if changes:
            if "frequency" in changes and not isinstance(signals[first], Sine):
                raise CosimError(f"factor frequency: the first input {spec['inputs'][0]!r} is not a sine")
            if not hasattr(signals[first], "amplitude"):
                raise CosimError(f"factor amplitude: the first input {spec['inputs'][0]!r} has no amplitude")
            signals[first] = replace(signals[first], **changes)
        commands = Commands(signals)
    else:
        commands = None
    parameters = {k: v for k, v in f.items() if k not in SPECIAL_FACTORS}
    preset = f.get("preset", spec["preset"])
    fmu = spec["fmu"]
    if fmu is None and spec.get("fmus") and preset in spec["fmus"]:
        fmu = spec["fmus"][preset]
    kwargs = dict(
        fmu=fmu,
        preset=preset,
        inputs=commands,
        duration=spec["duration"],
        macro_step=f.get("macro_step", spec["macro_step"]),
        parameters=parameters or None,
        plots=False,
        progress=False,
        output_dir=spec.get("folder"),
        record=spec.get("record", ()),
    )
    scheme = f.get("scheme", spec["scheme"])
    if scheme is not None:
        kwargs["scheme"] = scheme
    result = run_cosim(spec["model"], **kwargs)
    data = {c: np.asarray(result[c], float) for c in result.columns}
    if result.summary.get("rows_in_memory", 0) < result.summary.get("rows_recorded", 0) and spec.get("folder"):
        # a long run keeps a decimated copy in memory: the responses read every recorded row
        from cosim.output.results import read_columns

        data = {
            k: np.asarray(v, float)
            for k, v in read_columns(Path(result.output_dir) / "results.csv", list(result.columns)).items()
        }
    return result, commands, data


def _value_of(name: str, data: dict, result, spec: dict):
    """A signal (array) or an FMU parameter's value in this case: a factor, a value the master
    set at start, or the FMU's start value."""
    if name in data:
        return data[name]
    if name in spec["factors"]:
        return float(spec["factors"][name])
    initial = result.summary.get("initial_parameters") or {}
    if name in initial:
        return float(initial[name])
    from fmpy import read_model_description

    for v in read_model_description(result.summary["fmu"]).modelVariables:
        if v.name == name and v.start is not None:
            return float(v.start)
    raise CosimError(f"no recorded signal or FMU parameter {name!r} (recorded: {', '.join(list(data)[1:])})")


class UndefinedMeasure(ValueError):
    """A response that has no value for this case (e.g. D1/D2 with D2 = 0); the text says why."""


def _response(result, data: dict, r: dict, spec: dict, commands) -> float:
    import numpy as np

    from cosim.output.analysis import amplitude_at, energy, settling_time, step_overshoots

    if r["signal"] not in data:
        raise CosimError(
            f"response {r['name']}: no recorded signal {r['signal']!r} (recorded: {', '.join(list(data)[1:])})"
        )
    t, y = data["time"], data[r["signal"]]
    sel = slice(None)
    if r["window"] is not None:
        sel = (t >= r["window"][0]) & (t <= r["window"][1])
        t, y = t[sel], y[sel]
    if t.size == 0:
        raise UndefinedMeasure("no recorded row in its window" if r["window"] is not None else "no recorded row")
    kind = r["kind"]
    if kind == "max":
        return float(y.max())
    if kind == "min":
        return float(y.min())
    if kind == "rms":
        return float(math.sqrt(np.mean(y * y)))
    if kind == "final":
        return float(y[-1])
    if kind == "energy":
        try:
            effort = _value_of(r["pressure"], data, result, spec)
            ret = r.get("return_pressure", 0.0)
            back = _value_of(ret, data, result, spec) if isinstance(ret, str) else float(ret)
        except CosimError as e:
            raise CosimError(f"response {r['name']}: {e}") from None
        effort = effort[sel] if isinstance(effort, np.ndarray) else effort
        back = back[sel] if isinstance(back, np.ndarray) else back
        return energy(t, (effort - back) * y)
    if kind in STEP_KINDS:
        t_step = r.get("step_time")
        if t_step is None:
            t_step = _step_time(commands)
        if t_step is None:
            raise CosimError(f"response {r['name']}: no step in the inputs; give its 'step_time'")
        if kind == "settling_time":
            return settling_time(t, y, t_step, r.get("band") or 0.05)
        o = step_overshoots(t, y, t_step)
        if kind in ("d2", "d1_d2", "damping_ratio", "t_d2") and o.d2 == 0:
            raise UndefinedMeasure(
                "D2 = 0 (no second overshoot in the record: the response did not swing back, or the run is too short)"
                if o.d1 > 0
                else "D1 = D2 = 0 (no overshoot: an overdamped response or no step response)"
            )
        return float(
            {
                "d1": o.d1,
                "d2": o.d2,
                "d1_d2": o.ratio,
                "damping_ratio": o.damping_ratio,
                "step_level": o.settled,
                "t_d1": o.t1,
                "t_d2": o.t2,
            }[kind]
        )
    freq = r["frequency"] or spec["factors"].get("frequency")
    if freq is None and commands is not None:
        freq = next(iter(commands.signals.values())).frequency
    try:
        # a window gives the analysed span itself; without one the first half is taken as transient
        skip = 0.0 if r["window"] is not None else 0.5 * (t[-1] - t[0]) * freq
        return amplitude_at(t, y, freq, skip_periods=skip)
    except ValueError as e:
        raise UndefinedMeasure(str(e)) from None


# -- the study folder ---------------------------------------------------------------------------


class StudyFolder:
    """DIR/study.json (the fixed settings) and DIR/cases.csv (one row per finished case), under
    an exclusive lock: a second run into the same folder is refused while the first holds it."""

    def __init__(self, path, study: Study):
        self.path = Path(path)
        self.study = study
        self.table = self.path / TABLE
        self._lock = None
        self._fd = None  # the table, appended with os.write: a refused row leaves no buffer behind

    def open(self, retry_failed: bool = False) -> set[str]:
        """Lock the folder, check it belongs to this study; the keys of the cases already in its table
        (``retry_failed``: without those whose last row is ``failed``)."""
        import fcntl

        if self.path.exists() and not self.path.is_dir():
            raise CosimError(f"study folder {self.path}: exists and is not a folder")
        self.path.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path / ".lock", os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise CosimError(f"study folder {self.path}: another study is running into it") from None
        self._lock = fd
        fixed = json.loads(json.dumps(self.study.fixed()))
        meta = self.path / FIXED
        if meta.exists():
            try:
                old = json.loads(meta.read_text())
            except (OSError, ValueError):
                old = None
            if old != fixed:
                self.close()
                raise CosimError(
                    f"study folder {self.path}: holds another study (its settings, factor names or "
                    f"responses differ from {self.study.source}); choose a new folder (-o)"
                )
        elif any(p.name not in (".lock",) for p in self.path.iterdir()):
            self.close()
            raise CosimError(f"study folder {self.path}: holds files no study wrote; choose a new or empty folder (-o)")
        else:
            try:
                meta.write_text(json.dumps(fixed, indent=2) + "\n")
            except OSError as e:
                meta.unlink(missing_ok=True)
                self.close()
                if is_no_room(e):
                    raise no_room_error(e, meta) from None
                raise CosimError(f"study folder {self.path}: cannot write {FIXED} ({e.strerror})") from None
        done = set()
        columns = self.study.columns()
        if self.table.exists():
            with open(self.table, newline="") as fh:
                reader = csv.DictReader(fh)
                if reader.fieldnames != columns:
                    self.close()
                    raise CosimError(f"study folder {self.path}: {TABLE} has other columns than this study")
                last = {r["case"]: r["status"] for r in reader if r.get("status")}  # a cut last line has none
                done = {k for k, s in last.items() if not (retry_failed and s == "failed")}
        self._fd = os.open(self.table, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        size = os.fstat(self._fd).st_size
        if size == 0:
            header = io.StringIO()
            csv.writer(header).writerow(columns)
            self._append(header.getvalue())
        else:
            with open(self.table, "rb") as fh:
                fh.seek(-1, os.SEEK_END)
                if fh.read(1) != b"\n":  # a process killed mid-line: start the next row on its own line
                    self._append("\n")
        return done

    def _append(self, text: str) -> None:
        """Append ``text`` whole, or (disk full, file-size limit) cut the table back to where it was
        and raise NoRoomError: the table never ends in a partial row of this process."""
        data, start = text.encode(), os.lseek(self._fd, 0, os.SEEK_END)
        try:
            while data:
                data = data[os.write(self._fd, data) :]
            os.fsync(self._fd)
        except OSError as e:
            try:
                os.ftruncate(self._fd, start)
            except OSError:
                pass
            if is_no_room(e):
                raise no_room_error(e, self.table) from None
            raise CosimError(f"study folder {self.path}: cannot write {TABLE} ({e.strerror})") from None

    def add(self, row: dict) -> None:
        buffer = io.StringIO()
        csv.DictWriter(buffer, fieldnames=self.study.columns(), extrasaction="ignore").writerow(
            {k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()}
        )
        self._append(buffer.getvalue())

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None


def read_table(path) -> list[dict]:
    """The rows of a study table (cases.csv or its folder), numbers as floats where they parse."""
    p = Path(path)
    p = p / TABLE if p.is_dir() else p
    rows = []
    with open(p, newline="") as fh:
        for r in csv.DictReader(fh):
            if not r.get("status"):
                continue
            out = {}
            for k, v in r.items():
                try:
                    out[k] = float(v) if k not in ("case", "status", "message", "worker") and v != "" else v
                except ValueError:
                    out[k] = v
            rows.append(out)
    # a case retried (--retry-failed) has several rows: its last one counts
    last = {r["case"]: i for i, r in enumerate(rows)}
    return [r for i, r in enumerate(rows) if last[r["case"]] == i]


# -- the Dask run ---------------------------------------------------------------------------------


@dataclass
class StudyRun:
    total: int  # cases in the study
    skipped: int  # already in the table
    finished: int  # finished in this run
    remaining: int  # not in the table when the run ended
    interrupted: bool
    table: Path
    counts: dict
    plots: dict = field(default_factory=dict)


def _remote_security(scheduler: str, tls: dict | None):
    """The Security for ``--scheduler`` from ``--tls-ca-file/--tls-cert/--tls-key`` (None: Dask's
    own configuration, e.g. its ``distributed.comm.tls`` keys, decides)."""
    given = {k: v for k, v in (tls or {}).items() if v}
    if not given:
        return None
    names = {"ca_file": "--tls-ca-file", "cert": "--tls-cert", "key": "--tls-key"}
    missing = [names[k] for k in names if k not in given]
    if missing:
        raise CosimError(
            f"--scheduler {scheduler}: TLS needs --tls-ca-file, --tls-cert and --tls-key (missing {', '.join(missing)})"
        )
    if not scheduler.startswith("tls://"):
        raise CosimError(
            f"--scheduler {scheduler}: TLS options need a tls:// address (the scheduler "
            f"started with its certificate, docs/study.md)"
        )
    for k, option in names.items():
        if not Path(given[k]).is_file():
            raise CosimError(f"{option} {given[k]}: no such file")
    from distributed.security import Security

    return Security(
        require_encryption=True,
        tls_ca_file=given["ca_file"],
        tls_client_cert=given["cert"],
        tls_client_key=given["key"],
    )


def _client(workers, scheduler, tls: dict | None = None):
    """(client, the LocalCluster or None): the cluster at ``scheduler`` (with the ``tls`` files),
    or a local one of ``workers`` processes that only this process can talk to."""
    import dask
    from dask.distributed import Client, LocalCluster
    from distributed.security import Security

    if scheduler is not None:
        security = _remote_security(scheduler, tls)
        try:
            return Client(scheduler, timeout="20s", security=security), None
        except (OSError, ValueError, TypeError) as e:  # nothing listening, a malformed address, TLS refused
            if scheduler.startswith("tls://") and "TLS" in str(e):  # no certificate, or one the CA did not sign
                raise CosimError(
                    f"--scheduler {scheduler}: the TLS handshake failed ({e}); give the cluster's "
                    f"--tls-ca-file and a --tls-cert/--tls-key signed by that CA "
                    f"(docs/study.md, a cluster of machines)"
                ) from None
            raise CosimError(
                f"--scheduler {scheduler}: cannot reach a Dask scheduler there ({e}); start one "
                f"with `dask scheduler` and give the address it prints (docs/study.md)"
            ) from None
    if tls and any(tls.values()):
        raise CosimError(
            "--tls-ca-file/--tls-cert/--tls-key are for --scheduler; the local cluster makes its own certificate"
        )
    n = workers or os.cpu_count() or 1
    # a worker that dies mid-case: its case runs once more, then is recorded as failed; one case
    # per worker thread at a time, so that a death counts against that case alone
    import warnings

    # every core is a worker: what the workers, nannies and scheduler do besides the cases
    # takes CPU from them. Off: the statistical profiler (a thread sampling each worker's
    # stack); less often: the event-loop tick, the memory and the system monitors
    quiet = {
        "distributed.worker.profile.enabled": False,
        "distributed.admin.tick.interval": "500ms",
        "distributed.worker.memory.monitor-interval": "1s",
        "distributed.admin.system-monitor.interval": "5s",
    }
    # the scheduler runs whatever a connected client submits: every connection (client, workers,
    # nannies) is mutual TLS with a self-signed key made now, which only this process and its
    # workers hold (Dask writes it only for the moment of loading it, into a private temporary
    # folder); another user of the machine can reach the loopback port but not complete a
    # handshake. The HTTP servers serve no route (nothing about the cases on a plain port)
    closed = {"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}
    security = Security.temporary()
    with (
        dask.config.set(
            {
                "distributed.scheduler.allowed-failures": 1,
                "distributed.scheduler.worker-saturation": 1.0,
                **quiet,
                **closed,
            }
        ),
        warnings.catch_warnings(),
    ):
        # its health/metrics HTTP server (no dashboard) takes another port if 8787 is taken: fine
        warnings.filterwarnings("ignore", message="Port .* is already in use")
        try:
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                protocol="tls://",
                security=security,
                silence_logs=50,
            )  # cases report their own errors in their rows; stopping
            # a cluster mid-case makes workers log lost heartbeats
        except (RuntimeError, OSError) as e:  # Dask's "Cluster failed to start", e.g. no room for its files
            cause = e.__cause__ if isinstance(e.__cause__, OSError) else e
            if is_no_room(cause):
                raise no_room_error(cause, "the local Dask cluster's temporary files") from None
            raise CosimError(f"the local Dask cluster did not start ({e})") from None
    client = Client(cluster, security=security)
    client.register_plugin(_quiet_on_ctrl_c())
    return client, cluster


def _close_cluster(cluster, log) -> None:
    """Stop this study's local cluster, bounded: its rows are written by now, and a worker that
    will not stop (Dask's close has no limit of its own) must not hold the study's end for ever.
    Whatever is left is killed at this process's exit."""
    try:
        cluster.close(timeout=CLOSE_TIMEOUT)
    except TimeoutError:
        if log:
            log(f"cosim study: the local Dask cluster did not stop within {CLOSE_TIMEOUT:g} s; going on")


def _quiet_on_ctrl_c():
    """A plugin making this machine's workers ignore SIGINT: Ctrl-C in the terminal reaches the
    whole process group, and the study (this process) stops them itself, without their tracebacks."""
    from dask.distributed import WorkerPlugin

    class IgnoreSigint(WorkerPlugin):
        name = "cosim-study-ignore-sigint"

        def setup(self, worker):
            import signal
            import threading

            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    return IgnoreSigint()


def case_specs(study: Study, factor_sets, root: Path | None) -> list[dict]:
    """The task of each case (what a worker needs to run it), one per distinct case key."""
    specs, keys = [], set()
    for factors in factor_sets:
        k = case_key(factors)
        if k in keys:  # a design repeating a case runs it once
            continue
        keys.add(k)
        folder = None
        if root is not None and study.case_folders:
            name = study.folder_name(factors) if study.folder_name is not None else f"cases/{k}"
            folder = str(Path(root) / name)
        specs.append(
            dict(
                key=k,
                factors=factors,
                model=study.model,
                fmu=study.fmu,
                fmus=study.fmus,
                preset=study.preset,
                inputs=study.inputs,
                commands=study.commands,
                command_tables=study.command_tables,
                duration=study.duration,
                macro_step=study.macro_step,
                scheme=study.scheme,
                responses=study.responses,
                record=study.signals(),
                folder=folder,
            )
        )
    return specs


def execute(
    specs: list[dict],
    add_row,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    label: str = "study ",
    total: int | None = None,
    done: int = 0,
    refine=None,
    log=None,
    case_timeout: float = DEFAULT_CASE_TIMEOUT,
    tls: dict | None = None,
) -> tuple[int, bool, dict]:
    """Run the cases ``specs`` on Dask — a LocalCluster of ``workers`` processes, or the cluster
    at ``scheduler`` (``tls``: its CA, certificate and key files) — calling ``add_row(row)`` as
    each finishes (a case running longer than ``case_timeout`` s is a failed row and its worker
    is restarted); ``refine(rows)`` (optional),
    called when every submitted case has finished with all rows of this run, returns more specs
    to run on the same cluster (none: the run ends). Ctrl-C cancels the queued cases. Returns
    (cases finished, interrupted, counts by status)."""
    from cosim.output.progress import Progress

    counts = {"done": 0, "diverged": 0, "failed": 0}
    if not specs:
        return 0, False, counts
    total = done + len(specs) if total is None else total
    show = sys.stderr.isatty() if progress is None else progress
    bar = Progress(total, label=label, unit="cases", enabled=show, eta=True)
    bar.update(done, force=True)
    finished, interrupted, rows = 0, False, []
    check_case_timeout(case_timeout)
    client, cluster = _client(workers, scheduler, tls)
    futures, submitted = [], []

    def take(row):
        nonlocal finished
        try:
            add_row(row)  # a Ctrl-C raised in it comes after the row is written
        finally:
            rows.append(row)
            finished += 1
            counts[row["status"]] = counts.get(row["status"], 0) + 1
            bar.update(done + finished, row["status"], force=True)

    starts = None
    try:
        shipper = _Shipper(client, log) if scheduler is not None else None
        starts = _CaseStarts(client)  # before the first case is submitted
        while specs:
            try:
                futures = [
                    client.submit(
                        run_case,
                        s,
                        *(shipper.args(s) if shipper else ()),
                        key=f"case-{s['key']}",
                        pure=False,
                        retries=1,
                    )
                    for s in specs
                ]
                submitted += specs
                _gather(client, futures, specs, take, case_timeout, log, starts)
                specs = list(refine(rows)) if refine is not None else []
                if specs:
                    bar.total += len(specs)
            except KeyboardInterrupt:
                interrupted = True
                client.cancel(futures)
                break
    finally:
        from cosim.output.results import deferred_interrupt

        # the cases are over (done or cancelled): a Ctrl-C while the cluster stops waits for it
        with deferred_interrupt(force=False):
            try:
                if starts is not None:
                    starts.close()
                client.close(timeout=CLOSE_TIMEOUT)
            except TimeoutError:
                if log:
                    log(f"cosim study: the Dask client did not close within {CLOSE_TIMEOUT:g} s; going on")
            finally:
                if cluster is not None:
                    _close_cluster(cluster, log)
            if interrupted:
                _recover(submitted, {r["case"] for r in rows}, take)
        bar.close()
    # interrupted: some case did not finish, or the refinement was cut short
    return finished, interrupted and (finished < len(submitted) or refine is not None), counts


def check_case_timeout(value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value < math.inf):
        raise CosimError(f"case timeout {value!r} (--case-timeout): expected a number of seconds > 0")
    return float(value)


def _failed_row(spec: dict, message: str) -> dict:
    row = {
        "case": spec["key"],
        **spec["factors"],
        "status": "failed",
        "stopped_at": "",
        "message": message,
        "wall_time_s": math.nan,
        "worker": "",
    }
    row.update({r["name"]: math.nan for r in spec["responses"]})
    return row


class _CaseStarts:
    """The start of each case attempt, from the event run_case logs on its worker: future key →
    (monotonic time it started, worker address). Subscribed before any case is submitted: the
    scheduler forwards only the events logged after it has the subscription (it comes first on
    the client's one stream to it), and a case whose start was missed could never time out."""

    def __init__(self, client):
        self.client, self.started = client, {}
        client.subscribe_topic(CASE_STARTED, self._on_start)

    def _on_start(self, event) -> None:
        msg = event[1]
        # each attempt (a retry after a lost worker too) counts from its own start, on its own worker
        self.started[f"case-{msg['key']}"] = (time.monotonic(), msg["worker"])

    def close(self) -> None:
        self.client.unsubscribe_topic(CASE_STARTED)


def _gather(client, futures, specs, take, timeout: float, log, starts: _CaseStarts) -> None:
    """``take(row)`` for each case as it finishes. A case whose worker has been running it for
    ``timeout`` s (from its start in ``starts``) becomes a failed row at once, its future is
    cancelled and its worker restarted by its nanny: a case stuck in an FMU's C code cannot be
    stopped any other way, and it would hold the worker for ever."""
    from dask.distributed import as_completed

    by_key = {f.key: (f, s) for f, s in zip(futures, specs)}
    started = starts.started
    taken: set = set()
    # results fetched as each case ends (before a later death of that worker could lose them)
    pending = as_completed(futures, with_results=True, raise_errors=False)
    while len(taken) < len(by_key):
        for fut, result in pending.next_batch(block=False) if pending.has_ready() else ():
            if fut.key in taken:  # cancelled after its timeout: its row is in
                continue
            if fut.status == "error":  # a lost worker (KilledWorker) or a task error
                typ, exc, _ = result
                result = _failed_row(by_key[fut.key][1], f"{typ.__name__}: {exc}")
            elif not isinstance(result, dict):  # cancelled by someone else
                result = _failed_row(by_key[fut.key][1], f"{type(result).__name__}: {result}")
            taken.add(fut.key)
            take(result)
        now = time.monotonic()
        for key, (t0, worker) in list(started.items()):
            if key in taken or key not in by_key or now - t0 < timeout:
                continue
            fut, spec = by_key[key]
            taken.add(key)
            fut.cancel()
            take(_failed_row(spec, f"timeout after {timeout:g} s"))
            try:
                client.restart_workers([worker], raise_for_error=False)
            except Exception as e:  # noqa: BLE001 — no nanny (it cannot restart): say so once
                if log:
                    log(f"cosim study: could not restart worker {worker} after a timeout ({e})")
        if not pending.has_ready():
            time.sleep(0.05)


def _recover(specs, taken: set, take) -> None:
    """After a Ctrl-C: the rows of cases that finished while the run was stopping (their
    case.json is written), so that every complete case folder is in the table."""
    for s in specs:
        folder = s.get("folder")
        if s["key"] in taken or folder is None or not (Path(folder) / "case.json").is_file():
            continue
        try:
            row = json.loads((Path(folder) / "case.json").read_text())
        except (OSError, ValueError):
            continue
        try:
            take(row)
        except KeyboardInterrupt:  # already stopping
            pass


class _Shipper:
    """Workers on other machines have the package but neither this machine's FMU cache nor its
    files: each case's FMU and model file go to them as data of one task each, which a worker
    fetches once and keeps while its cases need it (run_case writes each once per worker)."""

    def __init__(self, client, log):
        self.client, self.log = client, log
        self._data: dict = {}

    def _scatter(self, key, data):
        # a task returning the data rather than client.scatter: scattered data whose workers
        # all died is lost (its cases would be cancelled); a task's result is computed again
        if key not in self._data:
            digest = hashlib.sha256(data if isinstance(data, bytes) else data.encode()).hexdigest()[:16]
            self._data[key] = self.client.submit(_shipped_data, data, key=f"shipped-{digest}", pure=False)
        return self._data[key]

    def args(self, spec: dict) -> tuple:
        from cosim.api import load_machine, resolve_fmu

        model_key = ("model", spec["model"])
        if model_key not in self._data:
            _, binding, path = load_machine(spec["model"])
            self._data[("binding", spec["model"])] = binding
            # a machine with further FMUs ([[cosim.fmus]]) names more files: workers read its own path
            text = Path(path).read_text() if not binding.fmus else None
            self._data[model_key] = self._scatter(("model-text", str(path)), text) if text is not None else None
        binding = self._data[("binding", spec["model"])]
        preset = spec["factors"].get("preset", spec["preset"])
        fmu = spec["fmu"] or (spec.get("fmus") or {}).get(preset)
        fmu_key = ("fmu", str(fmu), preset)
        if fmu_key not in self._data:
            try:
                path = resolve_fmu(binding, fmu, preset, log=self.log)  # built here if missing
                self._data[fmu_key] = self._scatter(("fmu-bytes", str(path)), Path(path).read_bytes())
            except CosimError:  # the case fails in its worker, with this message
                self._data[fmu_key] = None
        return self._data[fmu_key], self._data[model_key]


def _shipped_data(data):
    """The task holding a shipped FMU's bytes or model file's text (see _Shipper)."""
    return data


def run_study(
    study_file,
    output_dir,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    on_row=None,
    log=None,
    retry_failed: bool = False,
    plots: bool = True,
    case_timeout: float | None = None,
    tls: dict | None = None,
    max_cases: int = MAX_CASES,
) -> StudyRun:
    """Run every case of the study not yet in ``output_dir``'s table on Dask (``retry_failed``:
    failed cases too, their new rows superseding the old); then its plots
    (cosim.study.plots, from the whole table). ``on_row(row, n)`` is called after each row is
    written (a KeyboardInterrupt from it acts as Ctrl-C). ``case_timeout``: s of wall time a
    case may take (None: DEFAULT_CASE_TIMEOUT); ``tls``: the ca_file, cert and key files for a
    ``scheduler`` started with TLS; ``max_cases``: the most cases a study file may ask for."""
    if workers is not None and workers < 1:
        raise CosimError(f"--workers {workers}: must be ≥ 1")
    if case_timeout is not None:
        check_case_timeout(case_timeout)
    if isinstance(max_cases, bool) or not isinstance(max_cases, int) or max_cases < 1:
        raise CosimError(f"--max-cases {max_cases!r}: expected a whole number ≥ 1")
    study = study_file if isinstance(study_file, Study) else load_study(study_file, max_cases=max_cases)
    if case_timeout is None:
        case_timeout = DEFAULT_CASE_TIMEOUT
    check_factor_names(study, log)  # before the folder is touched or any case runs
    folder = StudyFolder(output_dir, study)
    created = not Path(output_dir).exists()
    done = folder.open(retry_failed=retry_failed)
    written = [0]
    try:
        specs = case_specs(study, study.cases, folder.path)
        total = len(specs)
        todo = [s for s in specs if s["key"] not in done]
        skipped = total - len(todo)
        if log and skipped:
            log(f"cosim study: {skipped} of {total} cases already in {folder.table}; running the other {len(todo)}")
        if todo and scheduler is None:
            _warm_cache(study, todo, log)

        def add(row):
            folder.add(row)
            written[0] += 1
            if on_row is not None:
                on_row(row, written[0])

        finished, interrupted, counts = execute(
            todo,
            add,
            workers=workers,
            scheduler=scheduler,
            progress=progress,
            total=total,
            done=skipped,
            log=log,
            case_timeout=case_timeout,
            tls=tls,
        )
    except (CosimError, NoRoomError):
        folder.close()
        if created and written[0] == 0:  # refused before any case (e.g. no scheduler there): no trace
            import shutil

            shutil.rmtree(folder.path, ignore_errors=True)
        raise
    finally:
        folder.close()
    run = StudyRun(total, skipped, finished, len(todo) - finished, interrupted, folder.table, counts)
    if plots and (finished or not list(folder.path.glob("study_*.png"))):
        run.plots = write_plots(study, folder.path, log)
    return run


def write_plots(study: Study, path: Path, log=None) -> dict:
    """The study's plots from its whole table (one PNG per response) and study_report.html."""
    try:
        rows = read_table(path)
    except OSError:
        return {}
    if not rows:
        return {}
    from cosim.study.plots import plot_study

    responses = [r["name"] for r in study.responses]
    try:
        files = dict(plot_study(rows, list(study.factors), responses, path))
    except Exception as e:  # noqa: BLE001 — the table is the result; a plot that fails must not hide it
        if log:
            log(f"cosim study: plots not written ({type(e).__name__}: {e})")
        files = {}
    from cosim.study.report import write_study_report

    try:  # the study's page (cosim/study/report.py): the table, responses, sensitivities
        files["report"] = write_study_report(rows, list(study.factors), responses, path)
    except Exception as e:  # noqa: BLE001 — as the plots
        if log:
            log(f"cosim study: study_report.html not written ({type(e).__name__}: {e})")
    return files


def check_factor_names(study: Study, log=None) -> None:
    """Refuse a factor that is no parameter of the study's FMU (the model's, built into the
    cache with the first preset the study runs): else every case would run and fail alike."""
    import difflib

    from fmpy import read_model_description

    names = [n for n in study.factors if n not in SPECIAL_FACTORS]
    if not names:
        return
    presets = study.factors.get("preset")
    first = presets[0] if isinstance(presets, list) and presets else study.preset
    if study.fmu is not None or (study.fmus and first in study.fmus):
        fmu = Path(study.fmu if study.fmu is not None else study.fmus[first])
    else:
        from cosim.api import load_machine, resolve_fmu

        _, binding, _ = load_machine(study.model)
        fmu = resolve_fmu(binding, None, first or None, log=log)
    params = {v.name for v in read_model_description(str(fmu)).modelVariables if v.causality == "parameter"}
    for n in names:
        if n not in params:
            close = difflib.get_close_matches(n, sorted(params), n=1)
            raise CosimError(
                f"{study.source}: [factors] {n}: no parameter of the FMU {fmu.name}"
                + (f" (did you mean {close[0]!r}?)" if close else "")
                + f"; factors are FMU parameters or {', '.join(SPECIAL_FACTORS)}"
            )


def _warm_cache(study: Study, todo: list[dict], log) -> None:
    """Build the local FMUs once before the workers start, so they do not build the same one at once."""
    if study.fmu is not None:
        return
    from cosim.api import load_machine, resolve_fmu

    _, binding, _ = load_machine(study.model)
    for p in sorted({s["factors"].get("preset", study.preset) or "" for s in todo}):
        try:
            resolve_fmu(binding, None, p or None, log=log)
        except CosimError:  # that preset's cases fail in the workers, each with this message
            pass


def run_from_cli(args) -> int:
    log = lambda m: print(m, file=sys.stderr)  # noqa: E731
    out = Path(args.output or f"results/study-{Path(args.study_file).stem}")
    if args.workers is not None and args.scheduler is not None:
        raise CosimError("--workers and --scheduler: give one (an existing cluster has its own workers)")
    tls = {"ca_file": args.tls_ca_file, "cert": args.tls_cert, "key": args.tls_key}
    if any(tls.values()) and args.scheduler is None:
        raise CosimError(
            "--tls-ca-file/--tls-cert/--tls-key are for --scheduler tls://...; the local cluster "
            "makes its own certificate"
        )
    run = run_study(
        args.study_file,
        out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=False if args.no_progress else None,
        log=log,
        case_timeout=args.case_timeout,
        tls=tls,
        max_cases=args.max_cases,
        retry_failed=getattr(args, "retry_failed", False),
        plots=not getattr(args, "no_plots", False),
    )
    counts = ", ".join(f"{v} {k}" for k, v in run.counts.items() if v)
    print(
        f"{run.finished} cases run ({counts or 'none'}), {run.skipped} already done, "
        f"{run.total} in the study; table: {run.table}"
    )
    if run.plots:
        print("plots: " + ", ".join(str(p) for p in run.plots.values()))
    if run.interrupted:
        print(
            f"cosim: interrupted; {run.remaining} of {run.total} cases remain — rerun the same command to run them",
            file=sys.stderr,
        )
        return 130
    return 3 if run.counts.get("failed") or run.counts.get("diverged") else 0
