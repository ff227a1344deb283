"""`cosim study STUDY.toml`: a general parameter study on Dask (issue 11), resumable.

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
import itertools
import json
import math
import os
import sys
import time
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from .errors import CosimError

RESPONSE_KINDS = ("max", "min", "rms", "final", "amplitude")
SPECIAL_FACTORS = ("preset", "amplitude", "frequency", "macro_step", "scheme")
TABLE = "cases.csv"
FIXED = "study.json"
BASE_COLUMNS = ("case", "status", "stopped_at", "message", "wall_time_s", "worker")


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
    factors: dict[str, list]          # name → values (grid) or {start, stop} (sample)
    design: dict
    responses: list[dict]
    cases: list[dict] = field(default_factory=list)

    def fixed(self) -> dict:
        """What must not change between a study folder's runs (the table's meaning and columns)."""
        return dict(model=self.model, fmu=self.fmu, preset=self.preset, inputs=self.inputs,
                    duration=self.duration, macro_step=self.macro_step, scheme=self.scheme,
                    factors=list(self.factors), responses=self.responses)

    def columns(self) -> list[str]:
        return ["case", *self.factors, *(r["name"] for r in self.responses), *BASE_COLUMNS[1:]]


def _err(source, message: str) -> CosimError:
    return CosimError(f"{source}: {message}")


def _number(src, where: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _err(src, f"{where} = {value!r}: expected a finite number")
    return float(value)


def _range(src, name: str, spec: dict) -> dict:
    unknown = set(spec) - {"start", "stop", "num"}
    if unknown:
        raise _err(src, f"[factors] {name}: unknown key {sorted(unknown)[0]!r} (a range has start, stop, num)")
    for k in ("start", "stop"):
        if k not in spec:
            raise _err(src, f"[factors] {name}: a range needs {k!r}")
    start, stop = _number(src, f"{name}.start", spec["start"]), _number(src, f"{name}.stop", spec["stop"])
    num = spec.get("num")
    if num is not None and (isinstance(num, bool) or not isinstance(num, int) or num < 1):
        raise _err(src, f"[factors] {name}.num = {num!r}: expected a whole number ≥ 1")
    return {"start": start, "stop": stop, "num": num}


def load_study(path) -> Study:
    """The checked study of a TOML file; CosimError with one message naming the first problem."""
    src = Path(path)
    try:
        data = tomllib.loads(src.read_text())
    except FileNotFoundError:
        raise CosimError(f"study file {src}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise CosimError(f"study file {src}: cannot read it ({e})") from None
    except tomllib.TOMLDecodeError as e:
        raise _err(src, f"not valid TOML ({e})") from None
    known = {"model", "fmu", "preset", "inputs", "duration", "macro_step", "scheme", "design", "factors",
             "responses"}
    for k in data:
        if k not in known:
            raise _err(src, f"unknown key {k!r} (known: {', '.join(sorted(known))})")
    base = src.parent

    def path_of(key):
        v = data.get(key)
        if v is None:
            return None
        if not isinstance(v, str) or not v:
            raise _err(src, f"{key} = {v!r}: expected a file path")
        p = Path(v).expanduser()
        return str(p if p.is_absolute() else (base / p).resolve())

    inputs = data.get("inputs", [])
    if isinstance(inputs, str):
        inputs = [inputs]
    if not isinstance(inputs, list) or not all(isinstance(i, str) for i in inputs):
        raise _err(src, "inputs: expected a list of `cosim run --input` texts, e.g. [\"lift.u=step:10@1\"]")
    if inputs:
        from .inputs import parse_signal
        for i in inputs:
            try:
                parse_signal(i)
            except CosimError as e:
                raise _err(src, f"inputs: {e}") from None
    if "duration" not in data:
        raise _err(src, "duration: missing (simulated time per case in s)")
    duration = _number(src, "duration", data["duration"])
    if duration <= 0:
        raise _err(src, f"duration = {duration:g}: must be > 0 s")
    macro_step = None if data.get("macro_step") is None else _number(src, "macro_step", data["macro_step"])
    scheme = data.get("scheme")
    if scheme is not None:
        _check_scheme(src, "scheme", scheme)
    preset = data.get("preset")
    if preset is not None and not isinstance(preset, str):
        raise _err(src, f"preset = {preset!r}: expected a preset name")

    design = data.get("design", {})
    if not isinstance(design, dict):
        raise _err(src, "design: expected a table ([design] sample = \"grid\" | \"lhs\" | \"sobol\", n, seed)")
    for k in design:
        if k not in ("sample", "n", "seed"):
            raise _err(src, f"[design] unknown key {k!r} (known: sample, n, seed)")
    sample = design.get("sample", "grid")
    if sample not in ("grid", "lhs", "sobol"):
        raise _err(src, f"[design] sample = {sample!r}: expected \"grid\", \"lhs\" or \"sobol\"")

    factors_in = data.get("factors", {})
    if not isinstance(factors_in, dict):
        raise _err(src, "factors: expected a table [factors] NAME = [values] or {start, stop, num}")
    factors: dict = {}
    for name, spec in factors_in.items():
        if isinstance(spec, dict):
            if name in ("preset", "scheme"):
                raise _err(src, f"[factors] {name}: a list of names, not a range")
            r = _range(src, name, spec)
            if sample == "grid" and r["num"] is None:
                raise _err(src, f"[factors] {name}: a range in a grid needs 'num'")
            factors[name] = r
        elif isinstance(spec, list) and spec:
            if sample != "grid":
                raise _err(src, f"[factors] {name}: a {sample} sample draws from ranges only; "
                                f"give {{start, stop}}")
            if name in ("preset", "scheme"):
                if not all(isinstance(v, str) for v in spec):
                    raise _err(src, f"[factors] {name}: expected a list of names")
                if name == "scheme":
                    for v in spec:
                        _check_scheme(src, "[factors] scheme", v)
            else:
                spec = [_number(src, f"[factors] {name}", v) for v in spec]
            factors[name] = spec
        else:
            raise _err(src, f"[factors] {name} = {spec!r}: expected a non-empty list or {{start, stop, num}}")
        if name in ("macro_step", "frequency") and not isinstance(spec, dict):
            if any(v <= 0 for v in factors[name]):
                raise _err(src, f"[factors] {name}: values must be > 0")
    if ("amplitude" in factors or "frequency" in factors) and not inputs:
        raise _err(src, "[factors] amplitude/frequency vary the first of 'inputs', and there is none")
    if "frequency" in factors and inputs and ":" in inputs[0] and "sine" not in inputs[0]:
        raise _err(src, "[factors] frequency varies the first input, which is not a sine")

    responses = data.get("responses", [])
    if not isinstance(responses, list) or not responses:
        raise _err(src, "responses: at least one [[responses]] table (name, signal, kind) is needed")
    names = set()
    for i, r in enumerate(responses, 1):
        where = f"[[responses]] #{i}"
        if not isinstance(r, dict):
            raise _err(src, f"{where}: expected a table")
        for k in r:
            if k not in ("name", "signal", "kind", "window", "frequency"):
                raise _err(src, f"{where}: unknown key {k!r} (known: name, signal, kind, window, frequency)")
        for k in ("signal", "kind"):
            if not isinstance(r.get(k), str):
                raise _err(src, f"{where}: needs {k!r} (a text)")
        if r["kind"] not in RESPONSE_KINDS:
            raise _err(src, f"{where}: kind = {r['kind']!r}: expected one of {', '.join(RESPONSE_KINDS)}")
        name = r.get("name", f"{r['kind']}_{r['signal']}")
        if not isinstance(name, str) or name in names or name in factors or name in BASE_COLUMNS:
            raise _err(src, f"{where}: name {name!r} is not a text or is used twice (factors, responses, "
                            f"{', '.join(BASE_COLUMNS)})")
        names.add(name)
        window = r.get("window")
        if window is not None:
            if not (isinstance(window, list) and len(window) == 2):
                raise _err(src, f"{where}: window = {window!r}: expected [t_start, t_end] in s")
            a, b = (_number(src, f"{where} window", w) for w in window)
            if not a < b:
                raise _err(src, f"{where}: window [{a:g}, {b:g}]: the start must be before the end")
            window = [a, b]
        freq = r.get("frequency")
        if r["kind"] == "amplitude":
            if freq is None and "frequency" not in factors and not (inputs and "sine" in inputs[0]):
                raise _err(src, f"{where}: an amplitude needs a frequency (its own 'frequency', the factor, "
                                f"or a sine as the first input)")
            if freq is not None and _number(src, f"{where} frequency", freq) <= 0:
                raise _err(src, f"{where}: frequency must be > 0 Hz")
        responses[i - 1] = {"name": name, "signal": r["signal"], "kind": r["kind"], "window": window,
                            "frequency": None if freq is None else float(freq)}

    study = Study(src, path_of("model"), path_of("fmu"), preset, inputs, duration, macro_step, scheme,
                  factors, dict(design, sample=sample), responses)
    study.cases = _design(study)
    return study


def _check_scheme(src, where, text):
    from .master import Scheme
    if not isinstance(text, str):
        raise _err(src, f"{where} = {text!r}: expected a scheme text")
    try:
        Scheme.parse(text)
    except (CosimError, ValueError) as e:
        raise _err(src, f"{where} {text!r}: {e}") from None


def _design(study: Study) -> list[dict]:
    """The cases: every combination (grid) or n points of a seeded LHS/Sobol sample of the ranges."""
    import numpy as np

    src, f, d = study.source, study.factors, study.design
    if not f:
        return [{}]
    if d["sample"] == "grid":
        axes = {k: (list(np.linspace(v["start"], v["stop"], v["num"])) if isinstance(v, dict) else v)
                for k, v in f.items()}
        return [dict(zip(axes, (float(x) if not isinstance(x, str) else x for x in combo)))
                for combo in itertools.product(*axes.values())]
    n, seed = d.get("n"), d.get("seed")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise _err(src, f"[design] n = {n!r}: a {d['sample']} sample needs a whole number of cases ≥ 1")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise _err(src, f"[design] seed = {seed!r}: expected a whole number")
    from scipy.stats import qmc
    engine = (qmc.LatinHypercube if d["sample"] == "lhs" else qmc.Sobol)(d=len(f), seed=seed)
    import warnings
    with warnings.catch_warnings():   # Sobol prefers powers of two; any n is allowed here
        warnings.simplefilter("ignore", UserWarning)
        unit = engine.random(n)
    lo = [v["start"] for v in f.values()]
    hi = [v["stop"] for v in f.values()]
    pts = qmc.scale(unit, np.minimum(lo, hi), np.maximum(lo, hi)) if any(a != b for a, b in zip(lo, hi)) \
        else np.tile(lo, (n, 1))
    return [dict(zip(f, map(float, row))) for row in pts]


def case_key(factors: dict) -> str:
    """A case's identity from its factor values (repr keeps every float bit)."""
    text = json.dumps({k: repr(v) for k, v in sorted(factors.items())})
    return hashlib.sha1(text.encode()).hexdigest()[:12]


# -- one case, in a worker process -------------------------------------------------------------

def run_case(spec: dict) -> dict:
    """Run one case (in a Dask worker): the row — factors, responses, status, wall time.
    A failing case is a row with its message, not an exception: it must not be retried."""
    import socket

    t0 = time.perf_counter()
    row = {"case": spec["key"], **spec["factors"], "status": "done", "stopped_at": "", "message": "",
           "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        result, commands = _simulate(spec)
        err = getattr(result, "error", None)
        if err is not None:
            row.update(status="diverged", stopped_at=getattr(err, "time", ""), message=str(err))
        for r in spec["responses"]:
            row[r["name"]] = _response(result, r, spec, commands)
    except Exception as e:  # noqa: BLE001 — any failure is this case's, recorded in its row
        row.update(status="failed", message=f"{type(e).__name__}: {e}" if not isinstance(e, CosimError) else str(e))
        for r in spec["responses"]:
            row.setdefault(r["name"], math.nan)
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def _simulate(spec: dict):
    from .api import run_cosim
    from .inputs import Commands, Sine, parse_signal

    f = spec["factors"]
    commands = None
    if spec["inputs"]:
        signals = dict(parse_signal(i) for i in spec["inputs"])
        first = next(iter(signals))
        changes = {k: f[k] for k in ("amplitude", "frequency") if k in f}
        if changes:
            if "frequency" in changes and not isinstance(signals[first], Sine):
                raise CosimError(f"factor frequency: the first input {spec['inputs'][0]!r} is not a sine")
            if not hasattr(signals[first], "amplitude"):
                raise CosimError(f"factor amplitude: the first input {spec['inputs'][0]!r} has no amplitude")
            signals[first] = replace(signals[first], **changes)
        commands = Commands(signals)
    parameters = {k: v for k, v in f.items() if k not in SPECIAL_FACTORS}
    kwargs = dict(fmu=spec["fmu"], preset=f.get("preset", spec["preset"]), inputs=commands,
                  duration=spec["duration"], macro_step=f.get("macro_step", spec["macro_step"]),
                  parameters=parameters or None, plots=False, progress=False)
    scheme = f.get("scheme", spec["scheme"])
    if scheme is not None:
        kwargs["scheme"] = scheme
    return run_cosim(spec["model"], **kwargs), commands


def _response(result, r: dict, spec: dict, commands) -> float:
    import numpy as np

    from .analysis import amplitude_at

    if r["signal"] not in result.columns:
        raise CosimError(f"response {r['name']}: no recorded signal {r['signal']!r} "
                         f"(recorded: {', '.join(result.columns[1:])})")
    t, y = np.asarray(result.time, float), np.asarray(result[r["signal"]], float)
    if r["window"] is not None:
        sel = (t >= r["window"][0]) & (t <= r["window"][1])
        t, y = t[sel], y[sel]
    if t.size == 0:
        return math.nan
    kind = r["kind"]
    if kind == "max":
        return float(y.max())
    if kind == "min":
        return float(y.min())
    if kind == "rms":
        return float(math.sqrt(np.mean(y * y)))
    if kind == "final":
        return float(y[-1])
    freq = r["frequency"] or spec["factors"].get("frequency")
    if freq is None and commands is not None:
        freq = next(iter(commands.signals.values())).frequency
    try:
        # a window gives the analysed span itself; without one the first half is taken as transient
        skip = 0.0 if r["window"] is not None else 0.5 * (t[-1] - t[0]) * freq
        return amplitude_at(t, y, freq, skip_periods=skip)
    except ValueError:
        return math.nan


# -- the study folder ---------------------------------------------------------------------------

class StudyFolder:
    """DIR/study.json (the fixed settings) and DIR/cases.csv (one row per finished case), under
    an exclusive lock: a second run into the same folder is refused while the first holds it."""

    def __init__(self, path, study: Study):
        self.path = Path(path)
        self.study = study
        self.table = self.path / TABLE
        self._lock = None
        self._file = None
        self._writer = None

    def open(self) -> set[str]:
        """Lock the folder, check it belongs to this study; the keys of the cases already in its table."""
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
                raise CosimError(f"study folder {self.path}: holds another study (its settings, factor names or "
                                 f"responses differ from {self.study.source}); choose a new folder (-o)")
        elif any(p.name not in (".lock",) for p in self.path.iterdir()):
            self.close()
            raise CosimError(f"study folder {self.path}: holds files no study wrote; choose a new or empty folder (-o)")
        else:
            meta.write_text(json.dumps(fixed, indent=2) + "\n")
        done = set()
        columns = self.study.columns()
        if self.table.exists():
            with open(self.table, newline="") as fh:
                reader = csv.DictReader(fh)
                if reader.fieldnames != columns:
                    self.close()
                    raise CosimError(f"study folder {self.path}: {TABLE} has other columns than this study")
                done = {r["case"] for r in reader if r.get("status")}   # a cut last line has no status
            self._file = open(self.table, "a", newline="")
        else:
            self._file = open(self.table, "w", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=columns, extrasaction="ignore")
        if self._file.tell() == 0:
            self._writer.writeheader()
        else:
            self._file.seek(0, os.SEEK_END)
            with open(self.table, "rb") as fh:
                fh.seek(-1, os.SEEK_END)
                if fh.read(1) != b"\n":   # a process killed mid-line: start the next row on its own line
                    self._file.write("\n")
        self._file.flush()
        return done

    def add(self, row: dict) -> None:
        self._writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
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
    return rows


# -- the Dask run ---------------------------------------------------------------------------------

@dataclass
class StudyRun:
    total: int          # cases in the study
    skipped: int        # already in the table
    finished: int       # finished in this run
    remaining: int      # not in the table when the run ended
    interrupted: bool
    table: Path
    counts: dict


def _client(workers, scheduler):
    import dask
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        return Client(scheduler, timeout="20s"), None
    n = workers or os.cpu_count() or 1
    # a worker that dies mid-case: its case runs once more, then is recorded as failed; one case
    # per worker thread at a time, so that a death counts against that case alone
    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.scheduler.worker-saturation": 1.0}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=50)   # cases report their own errors in their rows; stopping
                                                  # a cluster mid-case makes workers log lost heartbeats
    client = Client(cluster)
    client.register_plugin(_quiet_on_ctrl_c())
    return client, cluster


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


def run_study(study_file, output_dir, *, workers: int | None = None, scheduler: str | None = None,
              progress: bool | None = None, on_row=None, log=None) -> StudyRun:
    """Run every case of the study not yet in ``output_dir``'s table on Dask; ``on_row(row, n)``
    is called after each row is written (a KeyboardInterrupt from it acts as Ctrl-C)."""
    from .progress import Progress

    if workers is not None and workers < 1:
        raise CosimError(f"--workers {workers}: must be ≥ 1")
    study = study_file if isinstance(study_file, Study) else load_study(study_file)
    folder = StudyFolder(output_dir, study)
    done = folder.open()
    try:
        todo, keys = [], set()
        for factors in study.cases:
            k = case_key(factors)
            if k in keys:   # a design repeating a case runs it once
                continue
            keys.add(k)
            if k not in done:
                todo.append(dict(key=k, factors=factors, model=study.model, fmu=study.fmu, preset=study.preset,
                                 inputs=study.inputs, duration=study.duration, macro_step=study.macro_step,
                                 scheme=study.scheme, responses=study.responses))
        total = len(keys)
        skipped = total - len(todo)
        counts = {"done": 0, "diverged": 0, "failed": 0}
        if log and skipped:
            log(f"cosim study: {skipped} of {total} cases already in {folder.table}; running the other {len(todo)}")
        if not todo:
            return StudyRun(total, skipped, 0, 0, False, folder.table, counts)
        if scheduler is None:
            _warm_cache(study, todo, log)
        show = sys.stderr.isatty() if progress is None else progress
        bar = Progress(total, label="study ", unit="cases", enabled=show)
        bar.update(skipped, force=True)
        finished, interrupted = 0, False
        client, cluster = _client(workers, scheduler)
        futures = []
        try:
            from dask.distributed import as_completed
            futures = [client.submit(run_case, s, key=f"case-{s['key']}", pure=False, retries=1) for s in todo]
            by_key = {f.key: s for f, s in zip(futures, todo)}
            try:
                for fut in as_completed(futures):
                    try:
                        row = fut.result()
                    except Exception as e:  # noqa: BLE001 — a lost worker (KilledWorker) or a task error
                        s = by_key[fut.key]
                        row = {"case": s["key"], **s["factors"], "status": "failed", "stopped_at": "",
                               "message": f"{type(e).__name__}: {e}", "wall_time_s": math.nan, "worker": ""}
                        row.update({r["name"]: math.nan for r in study.responses})
                    folder.add(row)
                    finished += 1
                    counts[row["status"]] = counts.get(row["status"], 0) + 1
                    bar.update(skipped + finished, row["status"], force=True)
                    if on_row is not None:
                        on_row(row, finished)
            except KeyboardInterrupt:
                interrupted = True
                client.cancel(futures)
        finally:
            bar.close()
            try:
                client.close()
            finally:
                if cluster is not None:
                    cluster.close()
        remaining = len(todo) - finished
        return StudyRun(total, skipped, finished, remaining, interrupted, folder.table, counts)
    finally:
        folder.close()


def _warm_cache(study: Study, todo: list[dict], log) -> None:
    """Build the local FMUs once before the workers start, so they do not build the same one at once."""
    if study.fmu is not None:
        return
    from .api import load_machine, resolve_fmu
    _, binding, _ = load_machine(study.model)
    for p in sorted({s["factors"].get("preset", study.preset) or "" for s in todo}):
        try:
            resolve_fmu(binding, None, p or None, log=log)
        except CosimError:   # that preset's cases fail in the workers, each with this message
            pass


def add_command(sub) -> None:
    s = sub.add_parser("study", help="a parameter study from a TOML file on Dask, resumable (docs/study.md)")
    s.add_argument("study_file", metavar="STUDY.toml")
    s.add_argument("-o", "--output", help="study folder (default results/study-<file name>)")
    s.add_argument("--workers", type=int, help="local worker processes (default: all cores)")
    s.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on an existing Dask cluster instead")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.set_defaults(scheme=None)   # the study file names its scheme; the CLI's dispatch reads args.scheme


def run_from_cli(args) -> int:
    log = lambda m: print(m, file=sys.stderr)  # noqa: E731
    out = Path(args.output or f"results/study-{Path(args.study_file).stem}")
    if args.workers is not None and args.scheduler is not None:
        raise CosimError("--workers and --scheduler: give one (an existing cluster has its own workers)")
    run = run_study(args.study_file, out, workers=args.workers, scheduler=args.scheduler,
                    progress=False if args.no_progress else None, log=log)
    counts = ", ".join(f"{v} {k}" for k, v in run.counts.items() if v)
    print(f"{run.finished} cases run ({counts or 'none'}), {run.skipped} already done, "
          f"{run.total} in the study; table: {run.table}")
    if run.interrupted:
        print(f"cosim: interrupted; {run.remaining} of {run.total} cases remain — rerun the same command "
              f"to run them", file=sys.stderr)
        return 130
    return 3 if run.counts.get("failed") or run.counts.get("diverged") else 0
