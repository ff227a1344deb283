"""Cost of one co-simulation macro step of the jib-hydraulics FMU, by importer.

Runs, back to back in one process: the jib FMU and, as the peer, the
mass-spring-damper test FMU (trivial physics, the same FMI layer), each
  - through fmpy's FMU2Slave (setReal 6 inputs, doStep, getReal outputs),
  - through preallocated ctypes arrays calling the same three functions,
  - doStep alone through ctypes,
  - from C (dlopen, the floor: no Python),
  - through libcosim (one macro step of one slave).
Prints a Markdown table (median of repetitions, µs per macro step) with the ratio
jib/peer, and writes scripts/results/bench_fmu.json.

    python scripts/bench_fmu.py [--steps 2000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import ctypes
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from bench_common import RESULTS, machine  # noqa: E402  (this folder)

H = 1e-3

C_DRIVER = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; fprintf(stderr, "%s\n", m);
}
int main(int argc, char **argv) {
    void *so = dlopen(argv[1], RTLD_NOW);
    const char *guid = argv[2];
    int steps = atoi(argv[3]), nin = atoi(argv[4]), nout = atoi(argv[5]);
    fmi2ValueReference vin[16], vout[32];
    fmi2Real in[16], out[32];
    for (int i = 0; i < nin; i++) { vin[i] = (fmi2ValueReference)atoi(argv[6 + i]); in[i] = atof(argv[6 + nin + i]); }
    for (int i = 0; i < nout; i++) vout[i] = (fmi2ValueReference)atoi(argv[6 + 2 * nin + i]);
    fmi2InstantiateTYPE *inst = (fmi2InstantiateTYPE *)dlsym(so, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)dlsym(so, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter = (fmi2EnterInitializationModeTYPE *)dlsym(so, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_ = (fmi2ExitInitializationModeTYPE *)dlsym(so, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE *set = (fmi2SetRealTYPE *)dlsym(so, "fmi2SetReal");
    fmi2GetRealTYPE *get = (fmi2GetRealTYPE *)dlsym(so, "fmi2GetReal");
    fmi2DoStepTYPE *step = (fmi2DoStepTYPE *)dlsym(so, "fmi2DoStep");
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = inst("bench", fmi2CoSimulation, guid, "", &cb, fmi2False, fmi2False);
    if (!c) return 1;
    setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    enter(c); exit_(c);
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (int k = 0; k < steps; k++) {
        set(c, vin, (size_t)nin, in);
        if (step(c, k * 1e-3, 1e-3, fmi2True) != fmi2OK) return 2;
        get(c, vout, (size_t)nout, out);
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.6f\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / 1e3 / steps);
    return 0;
}
"""


def models(tmp: Path) -> dict:
    from conftest import MSD_TABLE

    from fmu_build.build import build_fmu

    return {
        "jib-hydraulics": dict(
            fmu=build_fmu("jib-hydraulics", tmp / "jib"),
            inputs={"lift.x": 0.2, "lift.v": 0.01, "lift.u": 5.0, "tilt.x": 0.1, "tilt.v": 0.0, "tilt.u": -3.0},
            outputs=[
                "lift.pA",
                "lift.pB",
                "lift.F",
                "lift.spool",
                "tilt.pA",
                "tilt.pB",
                "tilt.F",
                "tilt.spool",
                "supply.p",
            ],
        ),
        "mass-spring-damper (peer)": dict(
            fmu=build_fmu(MSD_TABLE, tmp / "msd"), inputs={"load.F": 1.0}, outputs=["mass.x", "mass.v", "support.F"]
        ),
    }


def per_step(run, steps: int, repeat: int) -> float:
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        run(steps)
        samples.append((time.perf_counter() - start) / steps * 1e6)
    return statistics.median(samples)


def _fmpy_once(spec, steps, mode):
    """One timed run of `steps` steps (µs per step); a function of its own so `run` closes over one instance."""
    from fmu_support import Instance

    inst = Instance(spec["fmu"]).initialize(spec["inputs"])
    vin, vout = inst.refs(spec["inputs"]), inst.refs(spec["outputs"])
    values = list(spec["inputs"].values())
    f = inst.fmu
    comp = ctypes.c_void_p(f.component)
    n_in, n_out = len(vin), len(vout)
    cvin = (ctypes.c_uint * n_in)(*vin)
    cin = (ctypes.c_double * n_in)(*values)
    cvout = (ctypes.c_uint * n_out)(*vout)
    cout = (ctypes.c_double * n_out)()
    set_real, get_real, do_step = f.dll.fmi2SetReal, f.dll.fmi2GetReal, f.dll.fmi2DoStep
    do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]

    def run(n):
        t = 0.0
        for k in range(n):
            t = k * H
            if mode == "fmpy":
                f.setReal(vin, values)
                f.doStep(currentCommunicationPoint=t, communicationStepSize=H)
                f.getReal(vout)
            elif mode == "ctypes":
                set_real(comp, cvin, n_in, cin)
                do_step(comp, t, H, 1)
                get_real(comp, cvout, n_out, cout)
            else:
                do_step(comp, t, H, 1)

    start = time.perf_counter()
    run(steps)
    us = (time.perf_counter() - start) / steps * 1e6
    inst.free()
    return us


def bench_fmpy(spec, steps, repeat, mode):
    return statistics.median([_fmpy_once(spec, steps, mode) for _ in range(repeat)])


def bench_c(spec, steps, repeat, driver: Path):
    from fmu_support import Instance, extract

    inst = Instance(spec["fmu"])
    vin, vout = inst.refs(spec["inputs"]), inst.refs(spec["outputs"])
    guid = inst.md.guid
    inst.free()
    so = next((extract(spec["fmu"]) / "binaries" / "linux64").glob("*.so"))
    argv = [
        str(driver),
        str(so),
        guid,
        str(steps),
        str(len(vin)),
        str(len(vout)),
        *map(str, vin),
        *map(repr, spec["inputs"].values()),
        *map(str, vout),
    ]
    return statistics.median(float(subprocess.check_output(argv, text=True)) for _ in range(repeat))


def bench_libcosim(spec, steps, repeat):
    from fmu_support import Instance
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    inst = Instance(spec["fmu"])
    vr = inst.vr
    inst.free()
    samples = []
    for _ in range(repeat):
        execution = CosimExecution.from_step_size(step_size=int(H * 1e9))
        slave = execution.add_local_slave(CosimLocalSlave(fmu_path=str(spec["fmu"]), instance_name="s"))
        for name, value in spec["inputs"].items():
            execution.real_initial_value(slave, vr[name], value)
        execution.step(1)
        start = time.perf_counter()
        execution.step(steps)
        samples.append((time.perf_counter() - start) / steps * 1e6)
    return statistics.median(samples)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    from fmu_build.build import find_compiler, fmi2_header_dir

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        specs = models(tmp)
        driver = tmp / "driver"
        (tmp / "driver.c").write_text(C_DRIVER)
        subprocess.check_call(
            [find_compiler(), "-O2", "-I", str(fmi2_header_dir()), str(tmp / "driver.c"), "-o", str(driver), "-ldl"]
        )
        rows = {}
        for name, spec in specs.items():
            rows[name] = {
                "fmpy FMU2Slave: setReal + doStep + getReal": bench_fmpy(spec, args.steps, args.repeat, "fmpy"),
                "ctypes, preallocated arrays: set + doStep + get": bench_fmpy(spec, args.steps, args.repeat, "ctypes"),
                "ctypes: doStep only": bench_fmpy(spec, args.steps, args.repeat, "step"),
                "C via dlopen: set + doStep + get (floor)": bench_c(spec, args.steps, args.repeat, driver),
                "libcosim: one macro step": bench_libcosim(spec, args.steps, args.repeat),
            }
    names = list(rows)
    print(
        f"µs per 1 ms macro step, median of {args.repeat} × {args.steps} steps "
        f"({platform.processor() or platform.machine()}, Python {platform.python_version()})\n"
    )
    print(f"| importer | {' | '.join(names)} | ratio jib / peer |")
    print("|---|" + "---|" * (len(names) + 1))
    for measure in rows[names[0]]:
        a, b = rows[names[0]][measure], rows[names[1]][measure]
        print(f"| {measure} | {a:.2f} | {b:.2f} | {a / b:.1f} |")
    out = RESULTS / "bench_fmu.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {
                "unit": "microseconds per macro step",
                "step_size": H,
                "steps": args.steps,
                "repeat": args.repeat,
                "machine": machine(),
                "results": rows,
            },
            indent=2,
        )
    )
    print(f"\nwritten {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
