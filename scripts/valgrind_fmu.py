#!/usr/bin/env python3
"""Valgrind leak and memory-error check of an FMU binary over many
instantiate / initialize / step / FMU-state / free cycles.

A small C driver (written here, compiled against the FMU's own sources/
headers) dlopens the FMU's shared object and, per cycle, for Co-Simulation
and Model Exchange: instantiates, makes refused calls (wrong state, bad value
reference, forged state bytes), initializes, steps (doStep, or setTime and
getDerivatives), gets, serializes, deserializes, restores and frees FMU
states (also reusing a state handed back in), resets, initializes again,
terminates and frees the instance. Run under valgrind --leak-check=full:
any definite/indirect/possible leak or memory error fails.

    python scripts/valgrind_fmu.py --fmu x.fmu [--cycles 20 --steps 50]
    python scripts/valgrind_fmu.py              # every shipped model (hydraulics_c/ tables)

Prints a JSON report per FMU; exit status 1 on any valgrind error or leak.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from sanitize_fmu import fmus_to_check  # this folder

ROOT = Path(__file__).resolve().parents[1]

DRIVER = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2FunctionTypes.h"

static int messages;
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category; (void)message;
    messages++;
}

#define LOAD(T, name) T name = (T)dlsym(lib, #name); if (!name) { fprintf(stderr, "missing %s\n", #name); return 2; }

int main(int argc, char **argv) {
    if (argc != 6) { fprintf(stderr, "usage: driver lib.so guid n_variables cycles steps\n"); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    const char *guid = argv[2];
    unsigned int nvars = (unsigned int)atoi(argv[3]);
    int cycles = atoi(argv[4]), steps = atoi(argv[5]);
    LOAD(fmi2InstantiateTYPE *, fmi2Instantiate) LOAD(fmi2FreeInstanceTYPE *, fmi2FreeInstance)
    LOAD(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode) LOAD(fmi2TerminateTYPE *, fmi2Terminate)
    LOAD(fmi2ResetTYPE *, fmi2Reset) LOAD(fmi2GetRealTYPE *, fmi2GetReal) LOAD(fmi2SetRealTYPE *, fmi2SetReal)
    LOAD(fmi2GetFMUstateTYPE *, fmi2GetFMUstate) LOAD(fmi2SetFMUstateTYPE *, fmi2SetFMUstate)
    LOAD(fmi2FreeFMUstateTYPE *, fmi2FreeFMUstate) LOAD(fmi2SerializedFMUstateSizeTYPE *, fmi2SerializedFMUstateSize)
    LOAD(fmi2SerializeFMUstateTYPE *, fmi2SerializeFMUstate) LOAD(fmi2DeSerializeFMUstateTYPE *, fmi2DeSerializeFMUstate)
    LOAD(fmi2DoStepTYPE *, fmi2DoStep) LOAD(fmi2SetTimeTYPE *, fmi2SetTime)
    LOAD(fmi2EnterContinuousTimeModeTYPE *, fmi2EnterContinuousTimeMode)
    LOAD(fmi2GetDerivativesTYPE *, fmi2GetDerivatives) LOAD(fmi2SetDebugLoggingTYPE *, fmi2SetDebugLogging)
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2ValueReference *vr = calloc(nvars, sizeof *vr);
    double *values = calloc(nvars, sizeof *values), derivatives[256];
    int accepted = 0;
    for (unsigned int k = 0; k < nvars; k++) vr[k] = k;
    for (int cycle = 0; cycle < cycles; cycle++) {
        for (int kind = 0; kind < 2; kind++) {
            fmi2Component c = fmi2Instantiate("valgrind", kind ? fmi2ModelExchange : fmi2CoSimulation, guid, NULL,
                                              &callbacks, fmi2False, cycle % 2 ? fmi2True : fmi2False);
            if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 3; }
            fmi2Component wrong = fmi2Instantiate("wrong", fmi2CoSimulation, "{nope}", NULL, &callbacks, 0, 0);
            if (wrong) { fprintf(stderr, "a wrong GUID was accepted\n"); return 3; }
            const char *categories[] = {"logAll"};
            fmi2SetDebugLogging(c, cycle % 3 == 0, 1, categories);
            fmi2DoStep(c, 0.0, 1e-3, fmi2False);           /* refused: not initialized */
            fmi2GetReal(c, vr, nvars, values);              /* refused */
            fmi2ValueReference bad = nvars + 7;
            fmi2GetReal(c, &bad, 1, values);                /* refused */
            fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
            fmi2EnterInitializationMode(c);
            if (fmi2ExitInitializationMode(c) == fmi2OK) accepted++;
            fmi2FMUstate saved = NULL, copy = NULL;
            fmi2GetFMUstate(c, &saved);
            for (int s = 0; s < steps; s++) {
                if (kind == 0) {
                    if (fmi2DoStep(c, s * 1e-3, 1e-3, fmi2False) == fmi2OK) accepted++;
                } else {
                    if (s == 0) fmi2EnterContinuousTimeMode(c);
                    fmi2SetTime(c, s * 1e-3);
                    fmi2GetDerivatives(c, derivatives, 0);  /* refused: wrong count (unless 0 states) */
                }
                fmi2GetReal(c, vr, nvars, values);          /* refused if a vr is not Real: fine */
                if (s % 10 == 0) fmi2GetFMUstate(c, &saved);  /* reuse the handle handed back */
            }
            size_t size = 0;
            fmi2SerializedFMUstateSize(c, saved, &size);
            fmi2Byte *bytes = malloc(size);
            fmi2SerializeFMUstate(c, saved, bytes, size);
            fmi2DeSerializeFMUstate(c, bytes, size, &copy);
            fmi2SetFMUstate(c, copy);
            bytes[size - 1] ^= 0x5a;                         /* damaged: refused */
            fmi2FMUstate refused = NULL;
            fmi2DeSerializeFMUstate(c, bytes, size, &refused);
            fmi2DeSerializeFMUstate(c, bytes, size - 1, &refused);
            free(bytes);
            fmi2FreeFMUstate(c, &copy);
            fmi2Reset(c);
            fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, 1.0);
            fmi2EnterInitializationMode(c);
            fmi2ExitInitializationMode(c);
            fmi2SetFMUstate(c, saved);
            fmi2FreeFMUstate(c, &saved);
            fmi2Terminate(c);
            fmi2FreeInstance(c);
        }
    }
    free(vr);
    free(values);
    printf("cycles %d accepted %d messages %d\n", cycles, accepted, messages);
    return 0;
}
"""


def check(fmu: Path, cycles: int, steps: int, workdir: Path) -> dict:
    from fmpy import read_model_description

    valgrind = shutil.which("valgrind")
    if not valgrind:
        return {"fmu": str(fmu), "skipped": "valgrind not installed"}
    unzipped = workdir / fmu.stem
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(unzipped)
    md = read_model_description(str(unzipped / "modelDescription.xml"), validate=False)
    library = unzipped / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    driver_c, driver = workdir / "driver.c", workdir / f"driver_{fmu.stem}"
    driver_c.write_text(DRIVER)
    cc = shutil.which("gcc") or shutil.which("cc") or "cc"
    build = subprocess.run(
        [cc, "-std=c99", "-g", "-O1", "-I", str(unzipped / "sources"), str(driver_c), "-o", str(driver), "-ldl"],
        capture_output=True,
        text=True,
    )
    if build.returncode != 0:
        raise RuntimeError(f"driver build failed:\n{build.stderr}")
    command = [
        valgrind,
        "--leak-check=full",
        "--show-leak-kinds=definite,indirect,possible",
        "--errors-for-leak-kinds=definite,indirect,possible",
        "--error-exitcode=99",
        str(driver),
        str(library),
        md.guid,
        str(len(md.modelVariables)),
        str(cycles),
        str(steps),
    ]
    result = subprocess.run(command, capture_output=True, text=True)
    log = result.stderr

    def number(pattern: str) -> int:
        found = re.search(pattern, log)
        return int(found.group(1).replace(",", "")) if found else 0

    return {
        "fmu": str(fmu),
        "exit": result.returncode,
        "driver": result.stdout.strip(),
        "errors": number(r"ERROR SUMMARY: ([\d,]+) errors"),
        "definitely_lost_bytes": number(r"definitely lost: ([\d,]+) bytes"),
        "indirectly_lost_bytes": number(r"indirectly lost: ([\d,]+) bytes"),
        "possibly_lost_bytes": number(r"possibly lost: ([\d,]+) bytes"),
        "allocations": number(r"total heap usage: ([\d,]+) allocs"),
        "log_tail": log[-3000:] if result.returncode != 0 else "",
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--fmu", type=Path, action="append", help="an FMU (repeatable)")
    source.add_argument("--model", action="append", help="a registered model name or table path (repeatable)")
    parser.add_argument("--cycles", type=int, default=20)
    parser.add_argument("--steps", type=int, default=50)
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    workdir = Path(tempfile.mkdtemp(prefix="fmu-valgrind-"))
    try:
        fmus = fmus_to_check(args.fmu, args.model, workdir / "fmus")
        failed = False
        for fmu in fmus:
            report = check(Path(fmu), args.cycles, args.steps, workdir)
            print(json.dumps(report, indent=1), flush=True)
            failed |= "skipped" not in report and report["exit"] != 0
        return 1 if failed else 0
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
