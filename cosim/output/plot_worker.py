"""A plotting process started with `cosim run`: it imports matplotlib while the run
computes, then draws the run's plots when the run hands them over.

Importing matplotlib costs about as much as the whole co-simulation of the default run;
done in a second process, from the command's first line, it overlaps the FMU set-up and
the simulation on the other core. The process is forked before anything heavy is
imported (no BLAS threads exist yet to be lost in the fork), ignores Ctrl-C (the parent
owns it and kills the worker when it gives up on the plots), and draws into a folder of
its own that the parent moves into the run's folder only when every plot is complete.
Where fork is missing, or anything about the worker fails, the parent draws the plots
itself, as without a worker.
"""

from __future__ import annotations

import os
import pickle
import shutil
import signal
import struct
import tempfile
from pathlib import Path

_current: PlotWorker | None = None


def start() -> PlotWorker | None:
    """Fork the worker (once per process); None where it cannot run — no fork, or numpy is
    already imported (a program calling the CLI in-process: its BLAS threads would not
    survive the fork, and there is no import left to overlap)."""
    global _current
    import sys

    if _current is not None or not hasattr(os, "fork") or "numpy" in sys.modules:
        return _current
    try:
        to_child_r, to_child_w = os.pipe()
        to_parent_r, to_parent_w = os.pipe()
        pid = os.fork()
    except OSError:
        return None
    if pid == 0:  # the worker: never returns
        os.close(to_child_w)
        os.close(to_parent_r)
        _serve(to_child_r, to_parent_w)
    os.close(to_child_r)
    os.close(to_parent_w)
    _current = PlotWorker(pid, to_child_w, to_parent_r)
    return _current


def current() -> PlotWorker | None:
    return _current


def _read_message(fd: int) -> bytes | None:
    header = _read_exact(fd, 8)
    if header is None:
        return None
    (size,) = struct.unpack("<Q", header)
    return _read_exact(fd, size)


def _read_exact(fd: int, size: int) -> bytes | None:
    chunks, left = [], size
    while left:
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _write_message(fd: int, data: bytes) -> None:
    view = memoryview(struct.pack("<Q", len(data)) + data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _serve(inbox: int, outbox: int) -> None:
    code = 1
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        from cosim.output import plots

        plots.warm_up()
        message = _read_message(inbox)
        if message is None:  # the run needs no plots (refused, or it ended early)
            code = 0
        else:
            result, model, binding, folder = pickle.loads(message)
            files = plots.plot_run(result, model, binding, Path(folder))
            _write_message(outbox, pickle.dumps({k: str(v) for k, v in files.items()}))
            code = 0
    except BaseException as e:  # the parent draws the plots itself on any failure
        try:
            _write_message(outbox, pickle.dumps({"error": f"{type(e).__name__}: {e}"}))
        except BaseException:
            pass
    finally:
        os._exit(code)


class PlotWorker:
    def __init__(self, pid: int, outbox: int, inbox: int):
        self.pid, self._outbox, self._inbox = pid, outbox, inbox
        self.used = False

    def plot(self, result, model, binding, work: Path) -> dict[str, Path] | None:
        """The run's plots drawn by the worker and moved into ``work``; None when the worker
        could not draw them (the caller draws them). A Ctrl-C while waiting kills the
        worker, leaves nothing of its drawing in ``work`` and propagates."""
        global _current
        if self.used:
            return None
        self.used = True
        _current = None
        scratch = Path(tempfile.mkdtemp(prefix=".plots-", dir=work.parent))
        try:
            try:
                payload = pickle.dumps((result, model, binding, str(scratch)), protocol=pickle.HIGHEST_PROTOCOL)
                _write_message(self._outbox, payload)
                os.close(self._outbox)
                self._outbox = None
                reply = _read_message(self._inbox)
            except (OSError, pickle.PicklingError, TypeError, AttributeError):
                self.stop()
                return None
            except BaseException:
                self.stop()
                raise
            self._reap()
            answer = pickle.loads(reply) if reply else {"error": "no answer"}
            if "error" in answer:
                return None
            files = {}
            for key, path in answer.items():
                target = work / Path(path).name
                os.replace(path, target)
                files[key] = target
            return files
        finally:
            shutil.rmtree(scratch, ignore_errors=True)

    def stop(self) -> None:
        """End the worker now (no plots from it)."""
        global _current
        if _current is self:
            _current = None
        try:
            os.kill(self.pid, signal.SIGKILL)
        except OSError:
            pass
        self._reap()

    def _reap(self) -> None:
        for fd in (self._outbox, self._inbox):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._outbox = self._inbox = None
        try:
            os.waitpid(self.pid, 0)
        except ChildProcessError:
            pass
