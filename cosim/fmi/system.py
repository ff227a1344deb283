"""A system of FMUs: the binding's further FMUs ([[cosim.fmus]]) and the connections
([[cosim.connections]]) between any output and any input (docs/system.md).

Instances: each extra FMU by its name, ``hydraulics`` (the binding's FMU) and
``mechanics`` (outputs only: a joint coordinate ``<joint>`` in rad or m, ``<joint>.rate``
in rad/s or m/s, a bound actuator's ``<actuator>.stroke`` in m and ``.strokeRate`` in
m/s — rad and rad/s for a rotary drive). A connection carries Real, Integer or Boolean,
the same type at both ends; units must match where either end declares one.

Per macro step t_k -> t_k+1 (the scheme's coupling; hooks in cosim/stepping/schemes.py):

* jacobi: every connection carries its source's value at t_k (all are read before any
  instance steps); the extra FMUs step from t_k, then the mechanics and hydraulics.
* gauss-seidel: the mechanics step first; then the extra FMUs in declaration order, each
  given its inputs just before its step from the current source values: the mechanics'
  and an earlier-declared FMU's are of t_k+1, a later-declared FMU's and the hydraulics'
  of t_k; then the hydraulics, whose connected inputs are read last (mechanics and every
  extra FMU at t_k+1).

Every extra FMU output is a results column ``INSTANCE.variable``.
"""

from __future__ import annotations

import difflib
from pathlib import Path

import numpy as np

from cosim.errors import CosimError
from cosim.stepping.fmu_group import FmuGroup

TYPES = ("Real", "Integer", "Boolean")
CHANNEL = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "Enumeration": "Integer"}  # FMI 2.0 calls


def _unit(v) -> str | None:
    unit = getattr(v, "unit", None)
    if unit is None and getattr(v, "declaredType", None) is not None:
        unit = getattr(v.declaredType, "unit", None)
    return unit or None


def resolve_extra_fmu(binding, extra, log=None) -> Path:
    """An extra FMU's file: an .fmu path (relative to the model file), else an fmu_build
    table path (.toml, relative to the model file) or model name, built into the FMU cache
    (the same cache as the binding's FMU) with its default start values."""
    from cosim.fmi.fmu_cache import ensure_fmu

    folder = binding.folder or Path.cwd()
    if extra.fmu.endswith(".fmu"):
        path = (folder / extra.fmu).resolve()
        if not path.is_file():
            raise CosimError(f"{binding.source}: [[cosim.fmus]] {extra.name!r}: FMU {path}: no such file")
        return path
    model = (folder / extra.fmu).resolve() if extra.fmu.endswith(".toml") else extra.fmu
    return ensure_fmu(model, log=log)


class Extra:
    """One extra FMU instance: its FmuSlave, its connected inputs and all its outputs by
    type. Real ones go through the slave's batched ctypes buffers; Integer and Boolean
    through one fmi2Set/GetInteger and one fmi2Set/GetBoolean call per step each; Enumeration
    ones (FMI 2.0 integers of a declared type) with the Integer ones."""

    def __init__(self, name: str, slave, parameters: dict):
        self.name, self.slave, self.parameters = name, slave, dict(parameters)
        md = slave.model_description
        outs = [v for v in md.modelVariables if v.causality == "output" and v.type in CHANNEL]
        self.out_names = {t: [v.name for v in outs if CHANNEL[v.type] == t] for t in TYPES}
        self.in_names = {t: [] for t in TYPES}
        self.int_in = np.zeros(0)
        self.bool_in = np.zeros(0)

    @property
    def record_names(self) -> list[str]:
        return [n for t in TYPES for n in self.out_names[t]]

    def add_input(self, name: str, kind: str) -> int:
        kind = CHANNEL[kind]
        self.in_names[kind].append(name)
        return len(self.in_names[kind]) - 1

    def bind(self) -> None:
        s = self.slave
        s.bind(self.in_names["Real"], self.out_names["Real"])
        vr = lambda names: [s.variable(n).valueReference for n in names]  # noqa: E731
        self._int_in_vr, self._bool_in_vr = vr(self.in_names["Integer"]), vr(self.in_names["Boolean"])
        self._int_out_vr, self._bool_out_vr = vr(self.out_names["Integer"]), vr(self.out_names["Boolean"])
        self.int_in = np.array([float(s.variable(n).start or 0) for n in self.in_names["Integer"]])
        self.bool_in = np.array(
            [float(str(s.variable(n).start).lower() in ("true", "1")) for n in self.in_names["Boolean"]]
        )
        nr, ni = len(self.out_names["Real"]), len(self.out_names["Integer"])
        self.values = np.zeros(nr + ni + len(self.out_names["Boolean"]))
        self._ri, self._ii, self._bi = slice(0, nr), slice(nr, nr + ni), slice(nr + ni, None)

    def write(self) -> None:
        """The inputs to the FMU; before its initialization as start values, which the slave
        sets after fmi2SetupExperiment (the Real ones go with ``initialize``)."""
        s = self.slave
        if not s.initialized:
            starts = dict(zip(self.in_names["Integer"], (int(round(v)) for v in self.int_in)))
            starts.update(zip(self.in_names["Boolean"], (bool(v) for v in self.bool_in)))
            if starts:
                s.set_parameters(starts)
            return
        if s.input_names:
            s.set_inputs()
        try:
            if self._int_in_vr:
                s.fmu.setInteger(self._int_in_vr, [int(round(v)) for v in self.int_in])
            if self._bool_in_vr:
                s.fmu.setBoolean(self._bool_in_vr, [bool(v) for v in self.bool_in])
        except Exception:
            raise CosimError(
                f"FMU {s.path.name} ({self.name}) refused its Integer/Boolean inputs; {s._log_text()}"
            ) from None

    def read(self) -> None:
        s = self.slave
        if s.output_names:
            s.get_outputs()
            self.values[self._ri] = s.outputs
        try:
            if self._int_out_vr:
                self.values[self._ii] = s.fmu.getInteger(self._int_out_vr)
            if self._bool_out_vr:
                self.values[self._bi] = [float(bool(v)) for v in s.fmu.getBoolean(self._bool_out_vr)]
        except Exception:
            raise CosimError(
                f"FMU {s.path.name} ({self.name}): reading its Integer/Boolean outputs failed; {s._log_text()}"
            ) from None

    def output_index(self, name: str) -> int:
        return self.record_names.index(name)


class System:
    """The extra FMUs and the connections of one CoSimulation (made in its __init__)."""

    def __init__(self, cosim, slaves: dict | None = None, log=None):
        from cosim.fmi.worker import open_slave

        b = cosim.binding
        self.cosim = cosim
        self.where = f"{b.source}: [cosim]"
        self.extras: list[Extra] = []
        self._own = slaves is None
        slaves = dict(slaves or {})
        try:
            for e in b.fmus:
                if e.name not in slaves:
                    slaves[e.name] = open_slave(resolve_extra_fmu(b, e, log), instance_name=e.name)
                for p in e.parameters:
                    slaves[e.name].variable(p, ("parameter",), f"parameter ({e.name} parameters)")
                self.extras.append(Extra(e.name, slaves[e.name], e.parameters))
            self.by_name = {x.name: x for x in self.extras}
            self._resolve(b.connections)
        except Exception:
            self.close()
            raise

    # ---- connections --------------------------------------------------------
    def _mechanics(self, name: str, c) -> tuple:
        """(kind, index, unit) of a mechanics signal; kind z, zd, x or xd."""
        cs = self.cosim
        model = cs.model
        coords = list(model.coordinate_names)
        units = {j.name: ("rad" if j.type == "revolute" else "m") for j in model.joints if j.type != "fixed"}
        acts = [a.actuator for a in cs.binding.actuators]
        rotary = {a.actuator: a.rotary for a in cs.binding.actuators}
        if name in coords:
            return "z", coords.index(name), units.get(name)
        base, _, tail = name.rpartition(".")
        if tail == "rate" and base in coords:
            u = units.get(base)
            return "zd", coords.index(base), (u + "/s") if u else None
        if tail in ("stroke", "strokeRate") and base in acts:
            u = "rad" if rotary[base] else "m"
            return ("x" if tail == "stroke" else "xd"), acts.index(base), u if tail == "stroke" else u + "/s"
        signals = (
            coords + [f"{n}.rate" for n in coords] + [f"{a}.stroke" for a in acts] + [f"{a}.strokeRate" for a in acts]
        )
        close = difflib.get_close_matches(name, signals, n=3, cutoff=0.5)
        raise CosimError(
            f"{self.where} connection {c.text}: the mechanics have no signal {name!r}"
            + (f"; close matches: {', '.join(close)}" if close else "")
            + f"; signals: {', '.join(signals)}"
        )

    def _fmu_variable(self, inst: str, name: str, causality, role: str, c):
        slave = self.cosim.slave if inst == "hydraulics" else self.by_name[inst].slave
        v = slave.variables.get(name)
        if v is None:
            close = difflib.get_close_matches(name, slave.variables, n=4, cutoff=0.5)
            raise CosimError(
                f"{self.where} connection {c.text}: {inst} (FMU {slave.path.name}) has no variable "
                f"{name!r} (wanted as {role})" + (f"; close matches: {', '.join(close)}" if close else "")
            )
        if v.causality not in causality:
            raise CosimError(
                f"{self.where} connection {c.text}: {inst}.{name} is a {v.causality}; "
                f"as {role} it must be {' or '.join(causality)}"
            )
        if v.type not in CHANNEL:
            raise CosimError(
                f"{self.where} connection {c.text}: {inst}.{name} is {v.type}; connections "
                f"carry Real, Integer, Boolean or Enumeration"
            )
        return v

    def _resolve(self, connections) -> None:
        cs = self.cosim
        self.hyd_sources: list[str] = []  # hydraulics outputs read by connections
        self.hyd_targets: list[str] = []  # hydraulics inputs fed, in slave.inputs order after the commands
        self.fed_commands: dict[str, str] = {}
        plan = []
        for c in connections:
            (si, sv), (ti, tv) = c.source, c.target
            if si == "mechanics":
                kind, index, s_unit = self._mechanics(sv, c)
                s_type = "Real"
                src = ("mechanics", kind, index)
            else:
                v = self._fmu_variable(
                    si,
                    sv,
                    ("output", "local") if si == "hydraulics" else ("output",),
                    "a connection's source (an output)",
                    c,
                )
                s_type, s_unit = v.type, _unit(v)
                src = (si, sv)
            v = self._fmu_variable(ti, tv, ("input",), "a connection's target (an input)", c)
            t_type, t_unit = v.type, _unit(v)
            if s_type != t_type:
                raise CosimError(
                    f"{self.where} connection {c.text}: type mismatch: {'.'.join(c.source)} is "
                    f"{s_type}, {'.'.join(c.target)} is {t_type} (a connection carries one type)"
                )
            if (s_unit or t_unit) and s_unit != t_unit:
                say = lambda end, u: f"{end} in {u!r}" if u else f"{end} declares no unit"  # noqa: E731
                raise CosimError(
                    f"{self.where} connection {c.text}: unit mismatch: "
                    f"{say('.'.join(c.source), s_unit)}, {say('.'.join(c.target), t_unit)}"
                )
            if ti == "hydraulics" and t_type != "Real":
                raise CosimError(
                    f"{self.where} connection {c.text}: hydraulics.{tv} is {t_type}; inputs of "
                    f"the hydraulics FMU take Real connections only"
                )
            if si == "hydraulics" and s_type != "Real":
                raise CosimError(
                    f"{self.where} connection {c.text}: hydraulics.{sv} is {s_type}; outputs of "
                    f"the hydraulics FMU give Real connections only"
                )
            plan.append((c, src, (ti, tv), t_type))
        # the buffers: hydraulics outputs/inputs are appended to its bound lists (master)
        for _c, src, (ti, tv), _t_type in plan:
            if src[0] == "hydraulics" and src[1] not in self.hyd_sources:
                self.hyd_sources.append(src[1])
            if ti == "hydraulics":
                if tv in cs.binding.command_names:
                    self.fed_commands[tv] = ".".join(c.source)
                self.hyd_targets.append(tv)
        self._plan = plan

    def bind(self) -> None:
        """After the master bound the hydraulics (its inputs end with ``hyd_targets``, its
        outputs with ``hyd_sources``): the getters and setters of every connection."""
        cs = self.cosim
        self.feeds = {x.name: [] for x in self.extras}
        self.feeds["hydraulics"] = []
        wants = []
        for _c, _src, (ti, tv), t_type in self._plan:
            if ti != "hydraulics":
                x = self.by_name[ti]
                wants.append((x.add_input(tv, t_type), x, t_type))
            else:
                wants.append(None)
        for x in self.extras:
            x.bind()
        for (_c, src, (ti, tv), _t_type), want in zip(self._plan, wants):
            get = self._getter(src)
            if want is None:
                arr, j = cs.slave.inputs, cs.slave.input_names.index(tv)
            else:
                j, x, kind = want
                arr = x.slave.inputs if kind == "Real" else x.bool_in if kind == "Boolean" else x.int_in
            self.feeds[ti].append((get, arr, j))
        self.group = FmuGroup(self.extras, self.feeds, fed_with=["hydraulics"])
        self.all_feeds = self.group.all_feeds
        self.record = [f"{x.name}.{n}" for x in self.extras for n in x.record_names]
        self._record_parts = [x.values for x in self.extras]

    def _getter(self, src):
        cs = self.cosim
        if src[0] == "mechanics":
            _, kind, i = src
            if kind in ("z", "zd"):
                arr = cs.sim.z if kind == "z" else cs.sim.zd
                return lambda: float(arr[i])
            state = cs._system_state
            return (lambda: float(state.x[i])) if kind == "x" else (lambda: float(state.xd[i]))
        if src[0] == "hydraulics":
            j = cs.slave.output_names.index(src[1])
            out = cs.slave.outputs
            return lambda: float(out[j])
        x = self.by_name[src[0]]
        j = x.output_index(src[1])
        return lambda: float(x.values[j])

    # ---- start and steps ----------------------------------------------------
    def initialize(self, t0: float = 0.0) -> None:
        """Each extra FMU in declaration order: its parameters, its inputs from the sources at
        t0 (an earlier one's initial outputs, the mechanics at rest, the hydraulics' initial
        outputs), fmi2 initialization, its outputs; then the hydraulics' connected inputs."""
        for x in self.extras:
            x.slave.set_parameters(x.parameters)
            self._feed(x.name)
            x.write()
            x.slave.initialize(t0)
            x.read()
        self._feed("hydraulics")

    def _feed(self, name: str) -> None:
        self.group.feed(name)

    def jacobi(self, t: float, H: float) -> None:
        """Every source at t_k first (the hydraulics' too), then the extra FMUs step
        (cosim/stepping/fmu_group.py)."""
        self.group.jacobi(t, H)

    def gauss_seidel(self, t: float, H: float) -> None:
        """After the mechanics' step: each extra FMU fed and stepped in turn, then the
        hydraulics fed (module text)."""
        self.group.gauss_seidel(t, H)
        self.group.feed("hydraulics")

    def record_values(self) -> np.ndarray:
        return np.concatenate(self._record_parts) if self._record_parts else np.zeros(0)

    def close(self) -> None:
        if self._own:
            for x in getattr(self, "extras", []):
                x.slave.close()
