"""Errors the harness reports to the user as one line naming the file and the field at fault.

Besides `InputError` (bad input: exit code 2), the command line reports a few failures of the
machine rather than of the input as one line too (`machine_problem`): a full disk, a path that
cannot be written, no free SITL instance.
"""
from __future__ import annotations

import errno
import os
import sqlite3
from os import PathLike

# The start of the RuntimeError harness/flying/launch.py's InstancePool.take raises when every instance of
# its range has a port in use (matched until it raises NoFreeInstance).
NO_FREE_INSTANCE = "no free SITL instance"
_DISK_FULL = {errno.ENOSPC, errno.EDQUOT}
_PATH_ERRORS = (PermissionError, IsADirectoryError, NotADirectoryError, FileExistsError)


def _one_line(text: str) -> str:
    """Collapse whitespace runs (newlines included) so a message always fits on one line."""
    return " ".join(str(text).split())


class InputError(ValueError):
    """Bad user input (scenario, mission file, store): its message is ONE line, `FILE[:LINE]: field: problem`."""

    def __init__(self, message: str) -> None:
        super().__init__(_one_line(message))

    @classmethod
    def at(cls, file: str | PathLike[str], field: str, problem: str, line: int | None = None) -> "InputError":
        """Build the error for `field` of `file` (and `line`, when the format has lines)."""
        where = f"{file}:{line}" if line is not None else f"{file}"
        return cls(f"{where}: {field}: {problem}" if field else f"{where}: {problem}")


def parse_failure(exc: ValueError) -> str:
    """What a parser's ValueError (other than a syntax error) says, for a one-line error: Python's
    int() refuses a number of more than 4300 digits (sys.get_int_max_str_digits)."""
    if "digits" in str(exc):
        return "a number has more than 4300 digits"
    text = _one_line(str(exc))
    return f"a value cannot be read ({text if len(text) <= 60 else text[:57] + '...'})"


class NoFreeInstance(RuntimeError):
    """Every SITL instance of a pool's range has a port in use (for harness/flying/launch.py's InstancePool.take
    to raise instead of a bare RuntimeError; the command line reports either in one line)."""


def _stat(path: str) -> os.stat_result | str | None:
    """os.stat, None if nothing is there, or the text of why it cannot be looked at."""
    try:
        return os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as exc:
        return exc.strerror or str(exc)


def path_problem(path: str | PathLike[str], folder: bool) -> str | None:
    """Why `path` cannot be used to write a file (folder False) or files into a folder (folder True), or None.

    Checked before anything starts, so that a bad --db or --out is reported in one line and nothing
    is created: an existing path must be of the right kind and writable; a new one needs its
    nearest existing ancestor to be a folder this user can create things in (the folders between
    are created later). Permission bits are what os.access says (they do not stop root).
    """
    full = os.path.abspath(os.fspath(path))
    st = _stat(full)
    if isinstance(st, str):
        return f"cannot be looked at ({st})"
    if st is not None:
        is_dir = os.path.isdir(full)
        if folder and not is_dir:
            return "exists and is not a folder"
        if not folder and is_dir:
            return "is a folder, not a file"
        if folder and not os.access(full, os.W_OK | os.X_OK):
            return "no permission to write in this folder"
        if not folder and not os.access(full, os.R_OK | os.W_OK):
            return "no permission to read and write this file"
        parent = os.path.dirname(full)
        if not folder and not os.access(parent, os.W_OK | os.X_OK):
            return f"no permission to write in its folder {parent}"
        return None
    ancestor = os.path.dirname(full)
    while True:
        st = _stat(ancestor)
        if isinstance(st, str):
            return f"{ancestor} cannot be looked at ({st})"
        if st is not None:
            break
        ancestor = os.path.dirname(ancestor)
    if not os.path.isdir(ancestor):
        return f"{ancestor} is a file, not a folder"
    if not os.access(ancestor, os.W_OK | os.X_OK):
        return f"no permission to create it in {ancestor}"
    return None


def disk_full(exc: BaseException) -> bool:
    """Whether `exc` (or what caused it) says the disk is full: ENOSPC / EDQUOT, or SQLite's SQLITE_FULL."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno in _DISK_FULL:
            return True
        if isinstance(e, sqlite3.Error) and (getattr(e, "sqlite_errorcode", None) == sqlite3.SQLITE_FULL
                                             or "database or disk is full" in str(e)):
            return True
        e = e.__cause__ or e.__context__
    return False


def machine_problem(exc: BaseException) -> str | None:
    """The one-line message for a failure of the machine rather than of the program, or None.

    A full disk, a path the OS refuses (no permission, a folder where a file was expected, a path
    under a regular file) and an exhausted pool of SITL instances are reported like bad input;
    anything else is a bug and keeps its traceback.
    """
    if disk_full(exc):
        where = getattr(exc, "filename", None)
        return f"{where}: the disk is full" if where else "the disk is full"
    if isinstance(exc, NoFreeInstance) or (isinstance(exc, RuntimeError) and str(exc).startswith(NO_FREE_INSTANCE)):
        return (f"{_one_line(str(exc))}: every instance in the range has a port in use (other flights or "
                "campaigns on this machine): try again when they have ended")
    if isinstance(exc, _PATH_ERRORS) and exc.filename:
        return f"{exc.filename}: cannot be used ({exc.strerror})"
    if isinstance(exc, OSError) and exc.errno == errno.EROFS and exc.filename:
        return f"{exc.filename}: cannot be written (read-only file system)"
    return None
