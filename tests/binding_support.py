"""Initialised bindings of one circuit file for the component tests (the binding compiles the
same C sources as the FMU): ``binding_factory(circuit)`` compiles it once and returns
``make(**values)``, a fresh CompiledModel with those start values, initialised (and evaluated
once with ``evaluate=True``)."""

from __future__ import annotations

from cosim.machine.hydraulics import CompiledModel


def binding_factory(circuit, evaluate: bool = False):
    CompiledModel(circuit)  # compile once

    def make(**values) -> CompiledModel:
        m = CompiledModel(circuit)
        m.set_many(values)
        m.initialize()
        if evaluate:
            m.evaluate()
        return m

    return make
