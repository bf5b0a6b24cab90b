"""Every file the Python modules write goes through these, as the C++ side's go through
common/files.h.

A whole file (`atomic_write_text`, `atomic_write_bytes`, and `atomic_path` for writers that
want a path: matplotlib's savefig, the animation writers, ffmpeg) is written to a temporary
beside it, flushed to the disk (fsync), checked, then renamed over the file (atomic on POSIX):
a failed write or a kill leaves the old file or the new one, never a torn one, and no
temporary. A log that grows a line at a time (results.jsonl, log.jsonl) gets `append_line`:
one write of the whole line, then fsync, so lines never tear. A failure raises WriteError,
"cannot write PATH: REASON" (the OSError's strerror: "No space left on device", "Read-only
file system", ...), and `exit_on_write_error` turns it into that one line on stderr and exit
status 2 in each module's main.

Testing: GALOPP_FAIL_WRITES=TEXT makes every write to a path containing TEXT fail as a full
disk would, as on the C++ side: a whole file's temporary is written, then the failure is
raised and the temporary removed; an append fails before anything is written.
"""
from __future__ import annotations

import contextlib
import errno
import functools
import os
import shutil
import sys
from pathlib import Path
from typing import Callable, Iterator

FAIL_WRITES = "GALOPP_FAIL_WRITES"


class WriteError(OSError):
    """A file that could not be written. str(): "cannot write PATH: REASON"; .filename is
    PATH, .strerror the reason, .errno the OSError's where there was one."""

    def __init__(self, path, reason: str, code: int | None = None, what: str = "write"):
        super().__init__(code, reason, str(path))
        self.message = f"cannot {what} {path}: {reason}"

    def __str__(self) -> str:
        return self.message

    @classmethod
    def of(cls, path, e: BaseException, what: str = "write") -> "WriteError":
        """The WriteError of path for an exception raised while writing it (e: an OSError's
        strerror, else the first line of its message)."""
        reason = getattr(e, "strerror", None) or (str(e).strip().splitlines() or [type(e).__name__])[0]
        return cls(path, reason, getattr(e, "errno", None), what)


def injected_failure(path) -> bool:
    """GALOPP_FAIL_WRITES: True when it is set and path contains its text (common/files.cpp's rule)."""
    text = os.environ.get(FAIL_WRITES)
    return bool(text) and text in str(path)


def fail_if_injected(path) -> None:
    """Raises the full disk's WriteError where GALOPP_FAIL_WRITES selects path. For writes
    done by another library's writer (the TensorBoard event files), checked before its flush."""
    if injected_failure(path):
        raise WriteError(path, os.strerror(errno.ENOSPC), errno.ENOSPC)


def temporary_path(path: Path) -> Path:
    """The temporary of path, beside it: NAME.tmp.EXT, the extension kept (matplotlib, Pillow
    and ffmpeg choose the format by it)."""
    return path.with_name(f"{path.stem}.tmp{path.suffix}")


def _unlink(path: Path) -> None:
    with contextlib.suppress(OSError):
        os.unlink(path)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _sync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """A temporary path beside path for a writer that wants a path (or opens one itself);
    once the block ends, the temporary is fsync'ed and renamed over path. An OSError inside
    the block or in the rename raises WriteError naming path; any failure (another exception
    too, which is raised as it is) removes the temporary and leaves the old file.

        with files.atomic_path(out / "figure.png") as tmp:
            fig.savefig(tmp)
    """
    path = Path(path)
    tmp = temporary_path(path)
    try:
        yield tmp
        if not tmp.exists():
            raise WriteError(path, f"the writer left no file at {tmp}")
        _sync(tmp)
        fail_if_injected(path)
    except WriteError:
        _unlink(tmp)
        raise
    except OSError as e:
        _unlink(tmp)
        raise WriteError.of(path, e) from e
    except BaseException:
        _unlink(tmp)
        raise
    try:
        os.replace(tmp, path)
    except OSError as e:
        _unlink(tmp)
        raise WriteError(path, e.strerror or str(e), e.errno, what=f"rename {tmp} to") from e


def atomic_write_bytes(path, data: bytes) -> None:
    """data as the whole of path (atomic_path: a temporary, written, fsync'ed, renamed)."""
    with atomic_path(path) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o666)
        try:
            _write_all(fd, data)
        finally:
            os.close(fd)


def atomic_write_text(path, text: str) -> None:
    """text (UTF-8, newlines as given) as the whole of path; see atomic_write_bytes."""
    atomic_write_bytes(path, text.encode("utf-8"))


def append_line(path, line: str) -> None:
    """Appends line and a newline to path (created when absent) in one write, then fsync:
    concurrent appenders never tear each other's lines. Raises WriteError naming path."""
    if "\n" in line:
        raise ValueError(f"append_line to {path}: the line holds a newline: {line!r}")
    fail_if_injected(path)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_CLOEXEC, 0o666)
        try:
            _write_all(fd, (line + "\n").encode("utf-8"))
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as e:
        raise WriteError.of(path, e) from e


@contextlib.contextmanager
def log_file(path) -> Iterator:
    """path opened (truncated) for a child process's stdout or stderr, which it fills while it
    runs; at the end of the block flushed, fsync'ed and closed. A failure to open, sync or
    close raises WriteError naming path."""
    fail_if_injected(path)
    try:
        f = open(path, "wb")
    except OSError as e:
        raise WriteError.of(path, e) from e
    try:
        yield f
    except BaseException:
        with contextlib.suppress(OSError):
            f.close()
        raise
    try:
        f.flush()
        os.fsync(f.fileno())
        f.close()
    except OSError as e:
        with contextlib.suppress(OSError):
            f.close()
        raise WriteError.of(path, e) from e


def make_directories(path) -> None:
    """mkdir -p; raises WriteError "cannot create directory PATH: REASON"."""
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise WriteError.of(path, e, what="create directory") from e


def copy_tree(src, dest, ignore: Callable | None = None) -> None:
    """shutil.copytree of src to dest (which must not exist) through a temporary folder
    beside it (DEST.tmp), every file fsync'ed, renamed to dest at the end: dest is the whole
    copy or absent. Raises WriteError naming dest."""
    dest = Path(dest)
    tmp = dest.with_name(dest.name + ".tmp")

    def copy(s, d):
        shutil.copy2(s, d)
        _sync(Path(d))

    try:
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(src, tmp, ignore=ignore, copy_function=copy)
        fail_if_injected(dest)
        os.rename(tmp, dest)
    except WriteError:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    except shutil.Error as e:  # copytree's list of (src, dst, reason) of the files it could not copy
        shutil.rmtree(tmp, ignore_errors=True)
        first = e.args[0][0] if e.args and isinstance(e.args[0], list) and e.args[0] else None
        raise WriteError(dest, str(first[2]) if first else str(e)) from e
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise WriteError.of(dest, e) from e


def exit_on_write_error(prog: str) -> Callable:
    """Decorates a module's main: a WriteError ends the command with one line on stderr,
    "PROG: cannot write PATH: REASON", and exit status 2 (the C++ CLI's status for a failed
    write or a refused input), never a traceback."""
    def wrap(main):
        @functools.wraps(main)
        def run(*args, **kwargs):
            try:
                return main(*args, **kwargs)
            except WriteError as e:
                print(f"{prog}: {e}", file=sys.stderr, flush=True)
                raise SystemExit(2) from None
        return run
    return wrap
