"""The C hydraulics of hydrocosim: physics only, C and data.

- the circuit runtime (circuit.h/.c, circuit_model.c): walks the node and component
  tables that fmu_build.circuit generates from a circuit file (models/*.toml);
- the component library (components/<type>.c/.h/.toml: cylinder, valve43, pump,
  pressure_source, relief_valve, check_valve, orifice, motor, accumulator,
  counterbalance_valve), each with its parameter table;
- the laws they share: oil (effective bulk modulus with entrained air), orifice
  (turbulent with a laminar blend), small_volume (the bracketed node solve);
- circuit_globals.toml: the circuit-wide parameters (oil, hoses, orifice, tank, solver).

No Python imports this package's code: fmu_build compiles it into FMUs, and
cosim.machine.hydraulics compiles the same files into a cffi binding.
"""

from pathlib import Path

SOURCE_DIR = Path(__file__).resolve().parent
