"""Temporary folders and worker processes removed on every way out of the process.

A normal exit, an exception and Ctrl-C run the owners' ``finally``/``close``; ``atexit``
catches what an owner forgot; SIGTERM (a service manager, ``kill``, a batch scheduler)
would end the process without either, so a handler removes the registered folders,
stops the registered worker processes and then ends the process by the signal as it
would have ended (the previous handler, or the default action). Only the process that
registered a thing removes it: a forked child (a sweep worker) inherits the registry
but not the ownership.
"""

from __future__ import annotations

import atexit
import os
import shutil
import signal
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

_folders: dict[str, int] = {}  # path -> pid of the process that owns it
_processes: dict[int, object] = {}  # pid -> subprocess.Popen, owned by os.getpid() at registration
_owner_of_processes: dict[int, int] = {}
_lock = threading.Lock()
_installed: list = []  # the previous SIGTERM handler, once ours is installed
_at_exit: list = []


def _remove_all() -> None:
    me = os.getpid()
    with _lock:
        folders = [p for p, pid in _folders.items() if pid == me]
        procs = [p for pid, p in _processes.items() if _owner_of_processes.get(pid) == me]
        for p in folders:
            _folders.pop(p, None)
        _processes.clear()
    for proc in procs:
        try:
            proc.kill()
            proc.wait(timeout=2.0)
        except Exception:
            pass
    for path in folders:
        shutil.rmtree(path, ignore_errors=True)


def _on_sigterm(signum, frame) -> None:
    _remove_all()
    previous = _installed[0] if _installed else signal.SIG_DFL
    if callable(previous):
        previous(signum, frame)
        return
    if previous == signal.SIG_IGN:
        return
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # end as the signal would have ended us
    os.kill(os.getpid(), signal.SIGTERM)


def _install() -> None:
    """atexit once; the SIGTERM handler once, from the main thread (where Python allows it)."""
    if not _at_exit:
        _at_exit.append(atexit.register(_remove_all))
    if _installed or threading.current_thread() is not threading.main_thread():
        return
    try:
        _installed.append(signal.signal(signal.SIGTERM, _on_sigterm))
    except (ValueError, OSError):  # not the main interpreter
        pass


def register_folder(path: str | Path) -> Path:
    """Remove ``path`` (a folder this process made) at exit or on SIGTERM, unless
    ``remove_folder`` removed it first."""
    _install()
    with _lock:
        _folders[str(path)] = os.getpid()
    return Path(path)


def make_folder(prefix: str) -> Path:
    """A new temporary folder, registered (``register_folder``)."""
    return register_folder(tempfile.mkdtemp(prefix=prefix))


def remove_folder(path: str | Path | None) -> None:
    """Remove a registered folder now (and forget it)."""
    if path is None:
        return
    with _lock:
        _folders.pop(str(path), None)
    shutil.rmtree(path, ignore_errors=True)


@contextmanager
def temporary_folder(prefix: str):
    """A registered temporary folder for the ``with`` block, removed on every way out."""
    path = make_folder(prefix)
    try:
        yield path
    finally:
        remove_folder(path)


def register_process(proc) -> None:
    """Kill ``proc`` (a subprocess.Popen) at exit or on SIGTERM unless ``forget_process``."""
    _install()
    with _lock:
        _processes[proc.pid] = proc
        _owner_of_processes[proc.pid] = os.getpid()


def forget_process(proc) -> None:
    with _lock:
        _processes.pop(proc.pid, None)
        _owner_of_processes.pop(proc.pid, None)
