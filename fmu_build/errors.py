"""The one exception hierarchy of hydrocosim (both packages), with the exit code of each kind.

Importable without numpy or cosim (fmu_build never imports cosim). Every error class of
hydrocosim derives from ``HydrocosimError`` through one of the kinds below, and keeps the
builtin base it always had (``TableError`` is still a ``ValueError``, ``BuildError`` a
``RuntimeError``, …), so callers catching those keep working. ``exit_code_of`` is the one
mapping from an exception to a CLI exit code; both CLIs use it through
``fmu_build.clitools.run_main``.
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_FAILED = 1  # a build or validation that failed
EXIT_BAD_INPUT = 2  # the user's input (option, file, value) is refused
EXIT_RUN_FAILED = 3  # a run that diverged or stopped early (its rows are kept)
EXIT_FMU_FAILED = 4  # an FMU crashed, exited or hung in its worker process (rows so far kept)
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT)
EXIT_CLOSED_PIPE = 141  # the reader of stdout went away (128 + SIGPIPE)


class HydrocosimError(Exception):
    """Root of hydrocosim's errors. ``exit_code``: what a CLI exits with; ``label``: the word
    after the program name in its one-line message (``cosim: error: …``)."""

    exit_code = EXIT_FAILED
    label = "error"


class InputError(HydrocosimError):
    """Bad input (an option, a model or input file, a value out of range): exit 2."""

    exit_code = EXIT_BAD_INPUT


class BuildFailure(HydrocosimError):
    """Something could not be compiled or validated (compiler missing or failing): exit 1."""

    exit_code = EXIT_FAILED
    label = "build failed"


class RunFailure(HydrocosimError):
    """A simulation that stopped: diverged, a step refused: exit 3."""

    exit_code = EXIT_RUN_FAILED


class FmuCrashed(RunFailure):
    """An FMU running in a worker process died by a signal, ended its process or did not
    answer in time, inside one FMI call: exit 4. ``instance`` and ``fmu`` name it, ``call``
    is the FMI function, ``time`` the simulation time of the call (None before the first
    step). ``variable``/``value`` as a run's stop reason reads them."""

    exit_code = EXIT_FMU_FAILED

    def __init__(self, message: str, instance: str = "", fmu: str = "", call: str = "", time: float | None = None):
        super().__init__(message)
        self.instance, self.fmu, self.call, self.time = instance, fmu, call, time
        self.variable, self.value = "fmu", float("nan")

    def __reduce__(self):
        return type(self), (str(self), self.instance, self.fmu, self.call, self.time)


def exit_code_of(exc: BaseException) -> int:
    """The CLI exit code for an exception that ended a command."""
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    if isinstance(exc, BrokenPipeError):
        return EXIT_CLOSED_PIPE
    if isinstance(exc, HydrocosimError):
        return exc.exit_code
    return EXIT_FAILED


__all__ = [
    "HydrocosimError",
    "InputError",
    "BuildFailure",
    "RunFailure",
    "FmuCrashed",
    "exit_code_of",
    "EXIT_OK",
    "EXIT_FAILED",
    "EXIT_BAD_INPUT",
    "EXIT_RUN_FAILED",
    "EXIT_FMU_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_CLOSED_PIPE",
]
