"""Atomic outputs: a folder or file appears complete at its final path, or not at all.

Work is written under a hidden temporary name beside the target (same file
system) and renamed into place at the end; on an exception, or a kill, only the
hidden temporary is left and the target is untouched.

**No silent replacement.** Without ``overwrite`` the target is checked when the
write starts *and* the final rename refuses a target that appeared meanwhile (a
second writer that finished first): the loser fails with a :class:`DetservoError`
and the winner's output stays as it was. The refusing rename is, in order of
preference:

1. ``renameat2(..., RENAME_NOREPLACE)`` (Linux 3.15+, glibc 2.28+, called through
   ctypes): the kernel checks and renames in one step, so it holds against any
   process, detservo or not, and needs no lock file;
2. ``renamex_np(..., RENAME_EXCL)`` (macOS), the same primitive;
3. elsewhere (a file system or libc without them), an exclusive ``fcntl.flock`` on
   a hidden ``.NAME.lock`` beside the target, held while the target is checked and
   the temporary renamed: it serialises detservo writers, which is what the plain
   ``os.rename`` cannot do (it replaces an empty folder and any file silently). On
   Windows ``os.rename`` itself refuses an existing target.

With ``overwrite`` a folder is swapped in with ``renameat2(RENAME_EXCHANGE)`` where
available (the target is never missing), else moved aside, replaced and removed.

**Stale temporaries.** A temporary is named ``.NAME.tmp-HOST-PID-RANDOM``, HOST a
short hash of the host name and PID the writer's process. Each new write to
``NAME`` removes the temporaries of writers on this host whose process is gone (a
killed run); those it cannot check (another host, an older naming) are reported on
stderr with a line saying they may be deleted, and left alone.

**Failed writes.** A full disk, a quota, a read-only file system or a refused
permission while the block writes (or while the output is renamed into place) removes
the temporary and raises one :class:`DetservoError` naming the output
(:func:`detservo.outputs.write_failure`); the target is left as it was.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import os
import re
import shutil
import socket
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

from detservo.errors import DetservoError
from detservo.outputs import write_failure

_HOST = hashlib.sha1(socket.gethostname().encode()).hexdigest()[:8]
_AT_FDCWD = -100
_RENAME_NOREPLACE = 1
_RENAME_EXCHANGE = 2
_RENAME_EXCL = 0x4  # macOS renamex_np
_UNSUPPORTED = {errno.EINVAL, errno.ENOSYS, getattr(errno, "ENOTSUP", errno.EINVAL)}

APPEARED = (
    "output appeared while this one was being written (another writer?); "
    "it was left as it is: pass --overwrite to replace it"
)


def _libc_function(name: str, argtypes: list):
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        function = getattr(libc, name)
    except (OSError, AttributeError, TypeError):
        return None
    function.argtypes = argtypes
    function.restype = ctypes.c_int
    return function


_renameat2 = (
    _libc_function(
        "renameat2", [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    )
    if sys.platform.startswith("linux")
    else None
)
_renamex_np = (
    _libc_function("renamex_np", [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_uint])
    if sys.platform == "darwin"
    else None
)


def _kernel_rename(src: Path, dst: Path, flags: int) -> bool:
    """Rename with ``flags`` (RENAME_NOREPLACE or RENAME_EXCHANGE) in the kernel.

    True when done, False when this platform or file system lacks the primitive;
    raises FileExistsError when NOREPLACE finds ``dst`` there.
    """
    if _renameat2 is not None:
        rc = _renameat2(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst), flags)
    elif _renamex_np is not None and flags == _RENAME_NOREPLACE:
        rc = _renamex_np(os.fsencode(src), os.fsencode(dst), _RENAME_EXCL)
    else:
        return False
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in _UNSUPPORTED:
        return False
    if err in (errno.EEXIST, errno.ENOTEMPTY):
        raise FileExistsError(err, os.strerror(err), str(dst))
    raise OSError(err, os.strerror(err), str(src))


@contextlib.contextmanager
def _lock_beside(target: Path) -> Iterator[None]:
    """Hold an exclusive flock on ``.NAME.lock`` beside ``target`` (no-op without fcntl)."""
    try:
        import fcntl
    except ImportError:  # Windows: os.rename refuses an existing target by itself
        yield
        return
    with open(target.parent / f".{target.name}.lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def rename_noreplace(src: str | os.PathLike, dst: str | os.PathLike) -> None:
    """Rename ``src`` to ``dst``; FileExistsError if ``dst`` exists, never replacing it."""
    src, dst = Path(src), Path(dst)
    if _kernel_rename(src, dst, _RENAME_NOREPLACE):
        return
    with _lock_beside(dst):
        if os.path.lexists(dst):
            raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(dst))
        os.rename(src, dst)


def _temporary(out: Path, suffix: str = "") -> Path:
    return out.parent / f".{out.name}.tmp-{_HOST}-{os.getpid()}-{uuid.uuid4().hex[:8]}{suffix}"


def _pid_alive(pid: int) -> bool | None:
    """Whether process ``pid`` runs on this host; None where that cannot be checked."""
    if os.name != "posix":
        return None  # os.kill(pid, 0) would terminate the process on Windows
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return None
    return True


def clean_stale(out: str | os.PathLike, suffix: str = "") -> list[Path]:
    """Remove the temporaries of dead writers to ``out``; report (stderr) the unknown ones.

    Returns the temporaries that were removed.
    """
    out = Path(out)
    pattern = re.compile(
        rf"\.{re.escape(out.name)}\.tmp-(?:([0-9a-f]{{8}})-([0-9]+)-)?[0-9a-f]{{8}}"
        rf"{re.escape(suffix)}"
    )
    try:
        entries = list(os.scandir(out.parent))
    except OSError:
        return []
    removed = []
    for entry in entries:
        match = pattern.fullmatch(entry.name)
        if not match:
            continue
        host, pid = match.groups()
        alive = _pid_alive(int(pid)) if host == _HOST else None
        path = Path(entry.path)
        if alive is False:
            with contextlib.suppress(FileNotFoundError):
                _remove(path)
            removed.append(path)
        elif alive is None:
            owner = f"pid {pid} on another host" if pid else "a writer of unknown process"
            sys.stderr.write(
                f"note: {path}: temporary output of {owner}; delete it if nothing is "
                f"writing {out} any more\n"
            )
    return removed


@contextlib.contextmanager
def atomic_dir(out: str | os.PathLike, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary folder that becomes ``out`` when the block succeeds.

    Without ``overwrite`` an ``out`` that exists, at the start or when the block
    ends, is refused with a DetservoError and left untouched.
    """
    out = Path(out)
    if os.path.lexists(out) and not overwrite:
        raise DetservoError("output exists (pass --overwrite to replace it)", where=out)
    tmp = _temporary(out)
    with _translated(out, tmp):
        out.parent.mkdir(parents=True, exist_ok=True)
        clean_stale(out)
        tmp.mkdir()
    try:
        yield tmp
        _publish_dir(tmp, out, overwrite)
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        failure = write_failure(exc, out, tmp)
        if failure is not None:
            raise failure from None
        raise


def _rename_or_refuse(tmp: Path, out: Path) -> None:
    """Rename ``tmp`` to ``out``; an ``out`` that appeared meanwhile is a DetservoError."""
    try:
        rename_noreplace(tmp, out)
    except FileExistsError:
        raise DetservoError(APPEARED, where=out) from None


def _publish_dir(tmp: Path, out: Path, overwrite: bool) -> None:
    if not overwrite:
        _rename_or_refuse(tmp, out)
        return
    with contextlib.suppress(FileExistsError):
        rename_noreplace(tmp, out)
        return
    if _kernel_rename(tmp, out, _RENAME_EXCHANGE):  # tmp now holds the old output
        _remove(tmp)
        return
    old = None
    with _lock_beside(out):
        if os.path.lexists(out):
            old = _temporary(out)
            os.rename(out, old)
        os.rename(tmp, out)
    if old is not None:
        _remove(old)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()


@contextlib.contextmanager
def atomic_file(out: str | os.PathLike, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary path that becomes ``out`` when the block succeeds.

    With ``overwrite`` (the default) it replaces ``out`` (os.replace); without, an
    ``out`` that exists at the start or when the block ends is refused with a
    DetservoError and left untouched.
    """
    out = Path(out)
    if not overwrite and os.path.lexists(out):
        raise DetservoError("output exists (pass --overwrite to replace it)", where=out)
    tmp = _temporary(out, out.suffix)
    with _translated(out, tmp):
        out.parent.mkdir(parents=True, exist_ok=True)
        clean_stale(out, out.suffix)
    try:
        yield tmp
        if overwrite:
            os.replace(tmp, out)
        else:
            _rename_or_refuse(tmp, out)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        failure = write_failure(exc, out, tmp)
        if failure is not None:
            raise failure from None
        raise


@contextlib.contextmanager
def _translated(out: Path, tmp: Path) -> Iterator[None]:
    """Raise a failed write in the block as the one-line error of :func:`write_failure`."""
    try:
        yield
    except OSError as exc:
        failure = write_failure(exc, out, tmp)
        if failure is None:
            raise
        raise failure from None


def append_whole(path: str | os.PathLike, text: str) -> None:
    """Append ``text`` to the file at ``path`` (created if missing), whole or not at all.

    A log grows by whole records: a write that fails part-way (a full disk) is cut back
    to the file's previous length before the error is raised, so no half line is left
    for a later reader.
    """
    path = Path(path)
    data = text.encode("utf-8")
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o666)
    try:
        before = os.fstat(fd).st_size
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
        except BaseException:
            os.ftruncate(fd, before)
            raise
    finally:
        os.close(fd)
