"""A write the machine refused for room (disk full, quota, file-size limit): one clear
message and exit 2, shared by every results writer (results.py, formats.py)."""

from __future__ import annotations

import errno

from fmu_build.errors import InputError

# errno of a write the machine refused for room: the disk (or quota) is full, or the
# process's file-size limit (RLIMIT_FSIZE, `ulimit -f`) is reached with SIGXFSZ ignored
_NO_ROOM = {
    errno.ENOSPC: "the disk is full",
    errno.EDQUOT: "the disk quota is used up",
    errno.EFBIG: "the file-size limit (ulimit -f) is reached",
}


def is_no_room(exc: BaseException) -> bool:
    """True for an OSError saying the output has no room (disk full, quota, file-size limit)."""
    return isinstance(exc, OSError) and exc.errno in _NO_ROOM


class NoRoomError(InputError):
    """A run's output refused for room (disk full, quota, file-size limit): one line, exit 2;
    the run's partial folder is removed (OutputFolder) and the previous results stay. Not a
    CosimError: the master must not take it for an FMU's failure and keep stepping."""


def no_room_error(exc: OSError, path=None) -> NoRoomError:
    """The one-line NoRoomError for an ``is_no_room`` OSError writing ``path``."""
    where = exc.filename or path or "the output"
    return NoRoomError(
        f"cannot write {where}: {_NO_ROOM[exc.errno]} ({exc.strerror}); "
        f"free some space or raise the limit, or choose another output folder (-o)"
    )
