"""Errors the harness reports to the user as one line naming the file and the field at fault.

Besides `InputError` (bad input: exit code 2), the command line reports a few failures of the
machine rather than of the input as one line too (`machine_problem`): a full disk, a path that
cannot be written, no free SITL instance.
"""
from __future__ import annotations

import contextlib
import errno
import os
import sqlite3
import stat
from os import PathLike
from typing import Iterator

# The start of the RuntimeError harness/flying/launch.py's InstancePool.take raises when every instance of
# its range has a port in use (matched until it raises NoFreeInstance).
NO_FREE_INSTANCE = "no free SITL instance"
_DISK_FULL = {errno.ENOSPC, errno.EDQUOT}
# The most an input file (scenario YAML, mission file, parameter file) may hold before it is read:
# far beyond any real one (a 700-item .plan is about 300 kB), and little enough to read at once.
MAX_INPUT_BYTES = 16 * 1024 * 1024
# The least free space a run's output needs before anything starts (a flight's logs, trace and
# stored evaluation are a few hundred kB; less than this is a disk that fills during the run).
MIN_FREE_BYTES = 1024 * 1024
_KINDS = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"), (stat.S_ISDIR, "a folder"))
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


def check_counts(args: object, limits: dict[str, tuple[int, int | None]]) -> None:
    """InputError naming the flag (`--repeats: must be at least 1, got 0`) for a count of the parsed
    command line outside its (least, most) limits; None values (not given) pass. Every subcommand
    checks its counts this way first, before a scenario is loaded or anything is stored or started."""
    for dest, (least, most) in limits.items():
        value = getattr(args, dest, None)
        if value is None:
            continue
        flag = "--" + dest.replace("_", "-")
        if value < least:
            need = "0 or more" if least == 0 else f"at least {least}"
            raise InputError(f"{flag}: must be {need}, got {value}")
        if most is not None and value > most:
            raise InputError(f"{flag}: must be in {least}..{most}, got {value}")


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


def _kind(mode: int) -> str:
    """What a file of this st_mode is, for a one-line error ("a FIFO (named pipe)", ...)."""
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def _size_problem(size: int, max_bytes: int | None) -> str | None:
    """Why a file of `size` bytes is too large to read as input, or None."""
    if max_bytes is not None and size > max_bytes:
        return f"{size / 2**20:.1f} MiB is larger than an input file may be ({max_bytes // 2**20} MiB)"
    return None


def input_file_problem(path: str | PathLike[str], max_bytes: int | None = MAX_INPUT_BYTES) -> str | None:
    """Why `path` cannot be read as an input file, or None: a regular file (or a symlink to one) of
    at most `max_bytes` (None: any size, e.g. a results store).

    Checked before a file is opened: a FIFO would block the read forever, /dev/zero would grow the
    process until the kernel kills it, a folder or a socket cannot be read at all.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "no such file"
    except OSError as exc:
        return f"cannot be looked at ({exc.strerror or exc})"
    if not stat.S_ISREG(st.st_mode):
        return f"is {_kind(st.st_mode)}, not a regular file"
    return _size_problem(st.st_size, max_bytes)


def read_input_bytes(path: str | PathLike[str], max_bytes: int | None = MAX_INPUT_BYTES) -> bytes:
    """The bytes of an input file, checked as `input_file_problem` says on the file that was opened
    (so a file swapped for a FIFO meanwhile cannot block); InputError `FILE: cannot read: ...`."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)     # a FIFO opens without a writer
    except FileNotFoundError:
        raise InputError.at(path, "", "cannot read: no such file") from None
    except OSError as exc:
        raise InputError.at(path, "", f"cannot read: {exc.strerror or exc}") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        why = (f"is {_kind(st.st_mode)}, not a regular file" if not stat.S_ISREG(st.st_mode)
               else _size_problem(st.st_size, max_bytes))
        if why:
            raise InputError.at(path, "", f"cannot read: {why}")
        try:
            data = f.read() if max_bytes is None else f.read(max_bytes + 1)
        except OSError as exc:
            raise InputError.at(path, "", f"cannot read: {exc.strerror or exc}") from None
    if max_bytes is not None and (why := _size_problem(len(data), max_bytes)):     # it grew while read
        raise InputError.at(path, "", f"cannot read: {why}")
    return data


def read_input_text(path: str | PathLike[str], max_bytes: int | None = MAX_INPUT_BYTES) -> str:
    """The UTF-8 text of an input file (scenario, mission file), read through `read_input_bytes`."""
    try:
        return read_input_bytes(path, max_bytes).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError.at(path, "", f"cannot read: not UTF-8 text (byte {exc.start})") from None


def free_space_problem(folder: str) -> str | None:
    """Why the file system of the existing `folder` cannot take a run's output, or None: less than
    MIN_FREE_BYTES free (for this user) is a disk that fills before the run is stored."""
    try:
        st = os.statvfs(folder)
    except OSError:
        return None                        # not knowable here: the writes themselves will say
    free = st.f_bavail * st.f_frsize
    if free < MIN_FREE_BYTES:
        return f"the disk is full ({free // 1024} KiB free in {folder}; a run needs at least {MIN_FREE_BYTES // 2**20} MiB)"
    return None


def path_problem(path: str | PathLike[str], folder: bool) -> str | None:
    """Why `path` cannot be used to write a file (folder False) or files into a folder (folder True), or None.

    Checked before anything starts, so that a bad --db or --out is reported in one line and nothing
    is created: an existing path must be of the right kind (a file a regular one: SQLite on a FIFO
    would block) and writable; a new one needs its nearest existing ancestor to be a folder this
    user can create things in (the folders between are created later); and the disk it is on must
    have room (free_space_problem). Permission bits are what os.access says (they do not stop root).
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
        if not folder and not stat.S_ISREG(st.st_mode):
            return f"is {_kind(st.st_mode)}, not a regular file"
        if folder and not os.access(full, os.W_OK | os.X_OK):
            return "no permission to write in this folder"
        if not folder and not os.access(full, os.R_OK | os.W_OK):
            return "no permission to read and write this file"
        parent = os.path.dirname(full)
        if not folder and not os.access(parent, os.W_OK | os.X_OK):
            return f"no permission to write in its folder {parent}"
        return free_space_problem(full if folder else parent)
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
    return free_space_problem(ancestor)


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


@contextlib.contextmanager
def disk_full_names(path: str | PathLike[str]) -> Iterator[None]:
    """Within it, a full disk that names no file (a write() of an open file) names `path`, the output
    it was being written under, so the one line harness/cli.py prints says where (machine_problem)."""
    try:
        yield
    except Exception as exc:
        if disk_full(exc) and not getattr(exc, "filename", None):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), os.fspath(path)) from exc
        raise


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
