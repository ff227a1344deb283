"""Results CSV written incrementally: a run that stops (divergence, Ctrl-C, a kill)
keeps every row it has flushed.

Format (like fmpy's): one quoted header row of column names, then one row per
recorded macro step, SI units (Pa, m, rad, N, V, s); `read_results` gives a dict
of numpy columns back.
"""

from __future__ import annotations

import csv
import os
import shutil
from pathlib import Path

import numpy as np

from cosim.output.room import NoRoomError, is_no_room, no_room_error  # noqa: F401  (public here too)

# --------------------------------------------------------------------------- CSV text
_CSV_C = None  # the compiled formatter (csv_format.c), False where it cannot be built


def _csv_formatter():
    """hc_format_csv of csv_format.c through ctypes (the call releases the GIL), or None where
    no compiler is at hand: the writer then formats in Python, the same text."""
    global _CSV_C
    if _CSV_C is None:
        import ctypes

        try:
            from cosim.stepping.compiled import compiled_library

            fn = compiled_library(Path(__file__).with_name("csv_format.c")).hc_format_csv
            fn.restype = ctypes.c_long
            fn.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_void_p]
            _CSV_C = fn
        except Exception:  # a build failure: the Python path writes the same bytes
            _CSV_C = False
    return _CSV_C or None


CSV_VALUE_MAX = 32  # bytes per value the C formatter may use (csv_format.c, HC_CSV_VALUE_MAX)


def format_csv_rows_python(block: np.ndarray, row_format: str | None = None) -> bytes:
    """The rows as "%.10g" text, one %-format over the whole block (the reference: the text
    np.savetxt(fmt="%.10g", delimiter=",") writes)."""
    row_format = row_format or ",".join(["%.10g"] * block.shape[1]) + "\n"
    return ((row_format * block.shape[0]) % tuple(block.ravel().tolist())).encode("ascii")


def format_csv_rows(
    block: np.ndarray, row_format: str | None = None, scratch: list | None = None
) -> bytes | memoryview:
    """The rows of a 2-D float block as CSV text, byte for byte ``format_csv_rows_python``'s,
    formatted in C where it is built (csv_format.c says why the digits are the same).
    ``scratch`` (a list the caller keeps): the C path formats into the buffer it holds, grown
    as needed, and returns a view of it, valid until the next call with the same list (a
    writer's blocks then reuse memory already mapped instead of a new buffer and a copy)."""
    fn = _csv_formatter()
    if fn is None or block.shape[1] == 0:
        return format_csv_rows_python(block, row_format)
    values = np.ascontiguousarray(block, dtype=np.float64)
    size = values.shape[0] * (values.shape[1] * CSV_VALUE_MAX + 1)
    if scratch is None:
        out = np.empty(size, dtype=np.uint8)
    else:
        if not scratch or scratch[0].size < size:
            scratch[:] = [np.empty(size, dtype=np.uint8)]
        out = scratch[0]
    n = fn(values.ctypes.data, values.shape[0], values.shape[1], out.ctypes.data)
    return out[:n].tobytes() if scratch is None else memoryview(out)[:n]


class ResultsWriter:
    """Appends blocks of rows to a CSV file, each block written through to the file at once.

    Unbuffered (os.write on the descriptor): a block the disk refuses (full, file-size
    limit) raises one CosimError here and nothing stays behind in a buffer for ``close``
    to fail on again."""

    def __init__(self, path: str | Path, columns: list[str]):
        self.path = Path(path)
        self.columns = list(columns)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.rows_written = 0
        self._row_format = ",".join(["%.10g"] * len(self.columns)) + "\n"
        self._refused: NoRoomError | None = None
        self._scratch: list = []  # the formatter's output buffer, kept across blocks
        _csv_formatter()  # built here (a first run compiles it), not in the first block of a timed loop
        self._write(",".join(f'"{c}"' for c in self.columns) + "\n")

    def _write(self, text: str | bytes | memoryview) -> None:
        data = memoryview(text.encode("ascii") if isinstance(text, str) else text)
        try:
            while data:  # os.write may take part of it (a limit reached mid-block)
                data = data[os.write(self._fd, data) :]
        except OSError as e:
            self.close()
            if is_no_room(e):
                self._refused = no_room_error(e, self.path)
                raise self._refused from None
            raise

    def write_block(self, block: np.ndarray) -> None:
        if block.size == 0:
            return
        if block.ndim != 2 or block.shape[1] != len(self.columns):
            raise ValueError(f"block has shape {block.shape}, expected (n, {len(self.columns)})")
        if self._refused is not None:  # a caller's clean-up flushing again: the same one line
            raise NoRoomError(str(self._refused))
        if self._fd is None:
            raise ValueError(f"{self.path}: the writer is closed")
        self._write(format_csv_rows(block, self._row_format, self._scratch))
        self.rows_written += block.shape[0]

    def close(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def read_results(path: str | Path):
    """Columns of a run's results by name (a dict of numpy arrays, cosim.output.formats.Results,
    with ``units`` and ``descriptions`` by name): ``path`` is a results.csv, results.mat or
    results.parquet, or a run folder (its first of results.mat, results.parquet, results.csv).
    A CSV's units come from the summary.json beside it (its "units"), where there is one."""
    from cosim.output import formats

    path = formats.results_file(path)
    if path.suffix == ".mat":
        return formats.read_mat(path)
    if path.suffix == ".parquet":
        return formats.read_parquet(path)
    columns = _read_csv(path)
    units: dict = {}
    summary = path.with_name("summary.json")
    if summary.is_file():
        import json

        try:
            units = dict(json.loads(summary.read_text()).get("units") or {})
        except (ValueError, AttributeError):
            units = {}
    return formats.Results(columns, units, None, path)


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        header = next(csv.reader(f))
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        data = np.zeros((0, len(header)))
    return {name: data[:, j] for j, name in enumerate(header)}


# --------------------------------------------------------------------------- in-memory rows
class RowKeeper:
    """The rows a run keeps in memory while every row streams to results.csv: at most
    ``max_rows`` (None: all), every ``stride``-th recorded row, the stride doubling (and
    every second kept row dropped) when the bound is reached, plus always the last row.
    Column maxima and minima are kept over every row, so a summary's peaks are exact.
    Memory is then flat in the run length: ≤ max_rows × columns × 8 bytes."""

    def __init__(self, n_columns: int, max_rows: int | None = None):
        if max_rows is not None and max_rows < 2:
            raise ValueError("max_rows must be ≥ 2")
        self.n_columns = n_columns
        self.max_rows = max_rows
        self.stride = 1
        self.rows_seen = 0
        self._cap = 1024 if max_rows is None else max_rows
        self._buf = np.empty((self._cap, n_columns))
        self._n = 0
        self._last = None
        self.maxima = np.full(n_columns, -np.inf)
        self.minima = np.full(n_columns, np.inf)

    def add(self, block: np.ndarray) -> None:
        n = block.shape[0]
        if n == 0:
            return
        with np.errstate(invalid="ignore"):
            np.fmax(self.maxima, block.max(axis=0), out=self.maxima)
            np.fmin(self.minima, block.min(axis=0), out=self.minima)
        first = self.rows_seen
        self.rows_seen += n
        self._last = block[-1].copy()
        # global indices first … first+n-1; keep those divisible by the stride
        start = (-first) % self.stride
        while True:
            take = block[start :: self.stride]
            room = self._cap - self._n
            if self.max_rows is None and take.shape[0] > room:
                self._grow(self._n + take.shape[0])
                room = self._cap - self._n
            if take.shape[0] <= room:
                self._buf[self._n : self._n + take.shape[0]] = take
                self._n += take.shape[0]
                return
            # full: keep every second row, double the stride, and place the rest of the block
            self._buf[: self._n // 2 + self._n % 2] = self._buf[: self._n : 2].copy()
            self._n = self._n // 2 + self._n % 2
            self.stride *= 2
            start = (-first) % self.stride

    def _grow(self, need: int) -> None:
        cap = max(need, 2 * self._cap)
        buf = np.empty((cap, self.n_columns))
        buf[: self._n] = self._buf[: self._n]
        self._buf, self._cap = buf, cap

    @property
    def decimated(self) -> bool:
        return self.stride > 1

    def data(self) -> np.ndarray:
        """The kept rows (a copy), the last recorded row included."""
        rows = self._buf[: self._n]
        if self._last is not None and (self.rows_seen - 1) % self.stride != 0:
            rows = np.vstack([rows, self._last])
        return rows.copy()


def read_columns(path: str | Path, names: list[str], chunk_rows: int = 100_000) -> dict[str, np.ndarray]:
    """Chosen columns of a results CSV at full resolution, read in chunks: memory is that
    of those columns only (e.g. the response of a long study run whose in-memory copy is
    decimated)."""
    import itertools

    path = Path(path)
    with open(path, newline="") as f:
        header = next(csv.reader(f))
        idx = [header.index(n) for n in names]
        parts = []
        while True:
            lines = list(itertools.islice(f, chunk_rows))
            if not lines:
                break
            block = np.loadtxt(lines, delimiter=",", ndmin=2, usecols=idx)
            parts.append(block)
    data = np.concatenate(parts) if parts else np.zeros((0, len(names)))
    return {n: data[:, j] for j, n in enumerate(names)}


# --------------------------------------------------------------------------- output folders
RUN_FILES = (
    "results.csv",
    "results.mat",
    "results.parquet",
    "summary.json",
    "case.json",
    "table.md",
    "table.json",
    "table.csv",
    "report.html",
    "study_report.html",
)


def _is_run_output(folder: Path) -> tuple[bool, str]:
    """(True, "") if every entry of ``folder`` is something a run or study writes (RUN_FILES,
    PNG plots, case folders of the same kind, hidden locks and partial runs), else
    (False, the first other entry): such a folder may be replaced by a new run."""
    for p in folder.iterdir():
        name = p.name
        if name.startswith(".") and (name.endswith(".lock") or ".partial-" in name or ".old-" in name):
            continue
        if p.is_symlink():
            return False, name
        if p.is_dir():
            ok, other = _is_run_output(p)
            if not ok:
                return False, f"{name}/{other}"
        elif not (name in RUN_FILES or name.endswith(".png")):
            return False, name
    return True, ""


class OutputFolder:
    """The output folder of one run or study, written as one consistent set.

    ``open()`` checks the path (not a file, its parent writable, an existing folder holds
    only run outputs), takes an exclusive lock (fcntl) on ``.<name>.lock`` beside it — a
    second run into the same folder is refused while the first holds it — and creates
    the working folder ``.<name>.partial-<pid>`` beside it, where the run writes (its
    rows incrementally). ``commit()`` moves the working folder into place, replacing the
    previous run's folder whole (no stale plots or summaries next to new data);
    ``discard()`` removes it when the run was refused before computing anything: the
    user's previous results are untouched either way. A process killed outright leaves
    its rows in the hidden partial folder (reported by the next run into that folder)."""

    @classmethod
    def checked(cls, final, log=None) -> OutputFolder | None:
        """The OutputFolder of ``final`` with its path checked now (before anything is
        computed), or None when there is no output folder."""
        if final is None:
            return None
        folder = cls(final, log=log)
        folder.check()
        return folder

    def __init__(self, final: str | Path, log=None):
        self.final = Path(final)
        self.log = log
        self.path: Path | None = None  # the working folder while open
        self.started = False  # set by the caller once rows are being computed
        self._lock_fd = None
        self._lock_path: Path | None = None

    # -- checks ---------------------------------------------------------------
    def check(self) -> None:
        """The checks of ``open`` that touch nothing: the path is usable (CosimError otherwise)."""
        from cosim.errors import CosimError

        final = self.final
        if final.exists() or final.is_symlink():
            if not final.is_dir():
                raise CosimError(
                    f"output folder {final}: exists and is not a folder; "
                    f"give a folder path (-o) that is new or holds a previous run"
                )
            ok, other = _is_run_output(final)
            if not ok:
                raise CosimError(
                    f"output folder {final}: holds {other!r}, which no run wrote; a run replaces "
                    f"its output folder whole, so choose a new or empty folder (-o)"
                )
        parent = final.resolve().parent if final.name in ("", ".", "..") else final.parent
        if final.resolve() == Path(final.resolve().anchor):
            raise CosimError(f"output folder {final}: the root folder cannot be an output folder")
        probe = parent
        while not probe.exists():
            probe = probe.parent
        if not probe.is_dir():
            raise CosimError(f"output folder {final}: {probe} is a file, not a folder")
        if not os.access(probe, os.W_OK | os.X_OK):
            raise CosimError(f"output folder {final}: cannot write into {probe} (permission denied)")

    def open(self) -> OutputFolder:
        import fcntl

        from cosim.errors import CosimError

        self.check()
        final = self.final.resolve()
        self.final_resolved = final
        parent = final.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise CosimError(f"output folder {self.final}: cannot create {parent} ({e.strerror})") from None
        lock = parent / f".{final.name}.lock"
        while True:
            try:
                fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as e:
                raise CosimError(f"output folder {self.final}: cannot create its lock {lock} ({e.strerror})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                try:
                    holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
                finally:
                    os.close(fd)
                raise CosimError(
                    f"output folder {self.final} is in use by another run (process {holder}, "
                    f"lock {lock}); wait for it to finish or choose another folder (-o)"
                ) from None
            try:  # the holder before us may have removed the file after we opened it: retry
                same = os.fstat(fd).st_ino == os.stat(lock).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self._lock_fd, self._lock_path = fd, lock
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            self.check()  # again, under the lock
            stale = sorted(parent.glob(f".{final.name}.partial-*"))
            if stale and self.log:
                self.log(
                    f"note: {', '.join(str(s) for s in stale)} hold(s) the rows of an earlier run into "
                    f"{self.final} that was killed; kept as they are"
                )
            self.path = parent / f".{final.name}.partial-{os.getpid()}"
            if self.path.exists():
                shutil.rmtree(self.path)
            self.path.mkdir()
        except BaseException as e:
            self._unlock()
            if is_no_room(e):
                raise no_room_error(e, lock) from None
            raise
        return self

    # -- endings ----------------------------------------------------------------
    def commit(self) -> Path:
        """Move the working folder into place (replacing a previous run's folder) and release
        the lock; the final path. Ctrl-C is held back for these few renames."""
        with deferred_interrupt(force=False):
            final = self.final_resolved
            old = None
            if final.exists():
                ok, other = _is_run_output(final) if final.is_dir() else (False, final.name)
                if not ok:  # something appeared in it during the run: keep both
                    keep = final.parent / f"{final.name}-{os.getpid()}"
                    os.replace(self.path, keep)
                    if self.log:
                        self.log(f"cosim: {final} changed during the run ({other!r}); this run is in {keep}")
                    self.path = None
                    self._unlock()
                    return keep
                old = final.parent / f".{final.name}.old-{os.getpid()}"
                os.replace(final, old)
            try:
                os.replace(self.path, final)
            except OSError:
                if old is not None:  # the previous run goes back where it was
                    os.replace(old, final)
                raise
            self.path = None
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
            self._unlock()
        return final

    def discard(self) -> None:
        """Remove the working folder (nothing computed in it) and release the lock."""
        if self.path is not None:
            shutil.rmtree(self.path, ignore_errors=True)
            self.path = None
        self._unlock()

    def _unlock(self) -> None:
        if self._lock_fd is not None:
            try:
                os.unlink(self._lock_path)  # while still holding it (waiters re-check the inode)
            except OSError:
                pass
            os.close(self._lock_fd)
            self._lock_fd = None

    def __enter__(self):
        return self.open()

    def __exit__(self, exc_type, exc, tb):
        if self.path is not None and (isinstance(exc, NoRoomError) or is_no_room(exc)):
            # no room for the output (results, summary, plots, the move into place): the
            # partial folder goes, so that it neither fills the disk nor confuses the next
            # run; the previous run's folder was never touched
            work = str(self.path)
            message = str(exc if isinstance(exc, NoRoomError) else no_room_error(exc, self.final))
            self.discard()
            raise NoRoomError(message.replace(work, str(self.final))) from None
        if self.path is not None:  # not committed: an error before or during the run
            if self.started:  # rows may have been computed: keep them where they are
                if self.log:
                    self.log(f"cosim: the run stopped on an error; its rows so far are in {self.path}")
                self.path = None
            else:
                self.discard()
        self._unlock()


class deferred_interrupt:
    """Hold back Ctrl-C (SIGINT) for a short section that must finish (writing a summary,
    moving a folder into place): the signal is recorded (``interrupted``) and not raised.
    With ``force`` a second Ctrl-C raises KeyboardInterrupt at once. With ``live`` the
    section starts with Ctrl-C raising KeyboardInterrupt (once) as usual, until ``hold()``
    — so a run's loop can be interrupted and the writing after it, from the very end of
    the loop, cannot. Outside the main thread (where no handler can be set) it does nothing."""

    def __init__(self, force: bool = True, live: bool = False):
        self.force = force
        self.live = live
        self.interrupted = False
        self._previous = None

    def hold(self) -> None:
        """From now on Ctrl-C is recorded, not raised."""
        self.live = False

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():

            def handler(signum, frame):
                if self.live:
                    self.live = False  # once: the loop's own handling must not be cut
                    raise KeyboardInterrupt
                if self.interrupted and self.force:
                    raise KeyboardInterrupt
                self.interrupted = True

            self._previous = signal.signal(signal.SIGINT, handler)
        return self

    def __exit__(self, *exc):
        import signal

        global _LATE_INTERRUPTS
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None
        if self.interrupted:
            _LATE_INTERRUPTS += 1


_LATE_INTERRUPTS = 0


def late_interrupts() -> int:
    """How many Ctrl-C a deferred_interrupt held back so far in this process (a sweep in
    this process stops after the case during which the count grew)."""
    return _LATE_INTERRUPTS
