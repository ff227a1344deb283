"""The run envelope: what every run shares around its steps, whatever steps it.

A caller checks its input first (nothing is written by a refused run), then makes a
``RunEnvelope``: the output folder's path is checked at once (``OutputFolder.checked``),
and entering the envelope opens the folder's working copy beside the final one. Inside,
the run gets its results writer (``results_writer``), progress bar (``progress_bar``)
and plot snapshot times; ``complete`` writes summary.json and the plots and moves the
folder into place, so that a refused or failed run never touches the previous results
(cosim.output.results.OutputFolder). ``exit_code`` is the one mapping of an ended run to the
command line's code.

With ``gate`` the envelope also holds Ctrl-C back from the end of the step loop on
(cosim.output.results.deferred_interrupt): the loop calls ``hold`` when it ends, and the files
are then written whatever the user presses (a second Ctrl-C skips the plots).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol

from cosim.output.formats import FILE_NAMES, Info, MatWriter, ParquetWriter, ResultsWriters, parse_formats
from cosim.output.progress import Progress
from cosim.output.results import OutputFolder, ResultsWriter, deferred_interrupt
from fmu_build.errors import EXIT_FMU_FAILED, EXIT_OK, EXIT_RUN_FAILED

SNAPSHOT_FRACTIONS = (0.0, 0.25, 0.5, 0.75, 1.0)  # of the run: the poses the plots draw

Log = Callable[[str], None]
Plotter = Callable[[Path], "dict[str, Path]"]


class EndedRun(Protocol):
    """What a run hands back to its envelope: its summary, files and stop reason."""

    summary: dict[str, Any]
    files: dict[str, Path]
    error: Any


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    path.write_text(json.dumps(summary, indent=2) + "\n")


def exit_code(result: EndedRun) -> int:
    """0 for a run that went to its end (or that its FMU ended); for one that stopped early,
    its stop's own code: 4 if an FMU crashed, exited or hung in its worker, else 3."""
    if result.error is None:
        return EXIT_OK
    code = getattr(result, "failure_code", None) or getattr(result.error, "exit_code", None)
    return code if code in (EXIT_RUN_FAILED, EXIT_FMU_FAILED) else EXIT_RUN_FAILED


class RunEnvelope:
    """The output folder, writer, progress, summary and plots of one run (module text)."""

    def __init__(
        self,
        output_dir: str | Path | None,
        *,
        log: Log | None = None,
        plots: bool = True,
        gate: bool = False,
        formats: Any = ("csv",),
        report: bool = False,
    ) -> None:
        self.formats = parse_formats(formats)  # checked with the path, before any work
        self.folder = OutputFolder.checked(output_dir, log=log)  # the path's checks: before any work
        self.log = log
        self.plots = plots
        self.report = report  # report.html after the plots (cosim/output/report.py)
        self.writer: Any = None
        self.units: dict[str, str] = {}
        self._gate_wanted = gate
        self.gate: deferred_interrupt | None = None
        self._stack = ExitStack()

    # ---- the folder -----------------------------------------------------------
    @property
    def work(self) -> Path | None:
        """The working folder the run writes into, or None (no output folder)."""
        return self.folder.path if self.folder is not None else None

    def __enter__(self) -> RunEnvelope:
        with ExitStack() as stack:
            if self.folder is not None:
                stack.enter_context(self.folder)
            if self._gate_wanted:
                self.gate = stack.enter_context(deferred_interrupt(live=True))
            self._stack = stack.pop_all()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> bool | None:
        self.close_writer()
        return self._stack.__exit__(exc_type, exc, tb)

    def hold(self) -> None:
        """The step loop has ended: from now on Ctrl-C waits for the files (with ``gate``)."""
        if self.gate is not None:
            self.gate.hold()

    # ---- while the run steps -------------------------------------------------
    def results_writer(self, columns: list[str], info: Info | None = None) -> Any:
        """The results files of the run's formats (results.csv by default; results.mat,
        results.parquet: cosim/output/formats.py) in the working folder, written block by
        block (``write_block``, ``close``); None without a folder. ``info``: {column: (unit,
        description)} for the binary formats' metadata and the summary's "units". From now
        on the run's rows count: a failure keeps them in the working folder."""
        work = self.work
        if work is None or self.folder is None:
            return None
        kinds = {"csv": ResultsWriter, "mat": MatWriter, "parquet": ParquetWriter}
        writers: list[Any] = []
        try:
            for fmt in self.formats:
                path = work / FILE_NAMES[fmt]
                writers.append(ResultsWriter(path, columns) if fmt == "csv" else kinds[fmt](path, columns, info))
        except BaseException:
            for w in writers:
                w.close()
            raise
        self.writer = writers[0] if len(writers) == 1 else ResultsWriters(writers)
        self.units = {c: u for c, (u, _) in (info or {}).items()}
        self.folder.started = True
        return self.writer

    def result_files(self, folder: Path) -> dict[str, Path]:
        """{"results": the CSV (else the first format's file), "results_mat", "results_parquet"}."""
        first = "csv" if "csv" in self.formats else self.formats[0]
        files = {"results": folder / FILE_NAMES[first]}
        files.update({f"results_{f}": folder / FILE_NAMES[f] for f in self.formats if f != "csv"})
        return files

    def close_writer(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None

    @staticmethod
    def progress_bar(duration: float, label: str, progress: bool | None) -> Progress:
        """A progress bar on stderr (default: when stderr is a terminal)."""
        show = sys.stderr.isatty() if progress is None else bool(progress)
        return Progress(duration, label=label, enabled=show)

    def snapshot_times(self, duration: float, t0: float = 0.0) -> tuple[float, ...]:
        """The times of the poses the plots draw (none without plots or a folder)."""
        if not (self.plots and self.work is not None):
            return ()
        return tuple(t0 + duration * f for f in SNAPSHOT_FRACTIONS)

    # ---- the end ------------------------------------------------------------
    def complete(
        self,
        result: EndedRun,
        plot: Plotter | None = None,
        interrupted: BaseException | None = None,
        on_interrupt: Callable[[], BaseException] | None = None,
        report: Plotter | None = None,
    ) -> BaseException | None:
        """Write summary.json and (``plot``, with plots on) the plots, then move the folder
        into place and point ``result.files`` (and ``output_dir``) at it. A Ctrl-C during the
        plots leaves them out (said in the summary). Returns the interruption to raise, if
        any: ``interrupted``, or ``on_interrupt()`` for a Ctrl-C in the plots."""
        self.close_writer()
        work = self.work
        if work is None or self.folder is None:
            return interrupted
        if self.units:
            result.summary.setdefault("units", self.units)
        write_summary(work / "summary.json", result.summary)
        files = {**self.result_files(work), "summary": work / "summary.json"}
        for key, draw in (("plots", plot if self.plots else None), ("report", report if self.report else None)):
            if draw is None:
                continue
            try:
                files.update(draw(work))
            except KeyboardInterrupt:
                result.summary[key] = "not written: interrupted"
                write_summary(work / "summary.json", result.summary)
                if interrupted is None:
                    interrupted = on_interrupt() if on_interrupt is not None else KeyboardInterrupt()
                break
        final = self.folder.commit()
        if self.gate is not None and self.gate.interrupted and interrupted is None and self.log:
            self.log("cosim: Ctrl-C came after the run had finished; its results are complete")
        result.output_dir = final  # type: ignore[attr-defined]
        result.files = {k: final / p.relative_to(work) for k, p in files.items()}
        return interrupted


def run_plots(result: Any, model: Any, binding: Any) -> Plotter:
    """The plots of a machine's run: drawn by the CLI's plot worker when one runs (matplotlib
    imported meanwhile in a second process), else here."""

    def plot(work: Path) -> dict[str, Path]:
        if result.data.shape[0] <= 1:
            return {}
        from cosim.output import plot_worker

        worker = plot_worker.current()
        made = worker.plot(result, model, binding, work) if worker is not None else None
        if made is None:
            from cosim.output.plots import plot_run

            made = plot_run(result, model, binding, work)
        return dict(made)

    return plot
