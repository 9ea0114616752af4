"""The checks every command makes on its outputs before any work, and the one line a failed
write becomes.

**In place.** :func:`check_not_in_place` refuses an output that *is* one of the command's
inputs, *contains* one (replacing the output would delete it) or lies *inside* an input
folder (the output would be written into what is being read). An output beside an input
(a sibling folder, a file in the folder of an input file) is fine. Paths are compared
twice, as written (made absolute, ``..`` removed) and resolved (symbolic links followed),
so neither a link to the input nor a link inside it slips through. A writer that only
adds report files to an existing folder and deletes nothing (``replaces=False``) may be
given a folder that contains an input; "is" and "lies inside" are refused for every
writer. The inputs are every file a command reads: the files a format reader opens
(:attr:`detservo.datasets.source.Source.files`), the files an input refers to (a
recipe's CutMix folder, a config's layouts), and where the images of a dataset or a
folder really live (:func:`real_folders`, so that a link inside an input that points
outward counts as well).

**Writable.** :func:`check_writable` refuses an output that cannot be created: a folder
that is a file, a file that is a folder, a broken link, a parent that takes no new
entries (read-only, no permission). :func:`check_output` makes both checks.

**Failed writes.** :func:`write_failure` turns the ``OSError`` of a write (a full disk,
an exceeded quota, a read-only file system, a refused permission) into a
:class:`~detservo.errors.DetservoError` naming the output; :mod:`detservo.atomic` raises
it after removing its temporary, so the output is either complete or as it was before.
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from collections.abc import Iterable
from pathlib import Path

from detservo.errors import DetservoError

# errors only a write can raise
WRITE_ONLY_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG})
PERMISSION_ERRNOS = frozenset({errno.EACCES, errno.EPERM})


def _forms(path: str | os.PathLike) -> tuple[str, str]:
    """``path`` as written (absolute, normalised) and resolved (links followed)."""
    return os.path.abspath(path), os.path.realpath(path)


def _within(inner: Path, outer: Path) -> bool:
    """Whether ``inner`` is ``outer`` or lies below it (both absolute)."""
    return inner == outer or outer in inner.parents


def _below(inner: str, outer: str) -> bool:
    """Whether the absolute path ``inner`` lies strictly below the absolute ``outer``."""
    return inner.startswith(outer.rstrip(os.sep) + os.sep)


def _input_forms(
    source: str | os.PathLike, real_dirs: dict[str, str]
) -> tuple[str, str, bool] | None:
    """An input as written and resolved (:func:`_forms`) and whether it is a folder; None
    when it does not exist. A file that is not a link is resolved as its folder (once per
    folder, kept in ``real_dirs``) joined with its name: one ``lstat`` per file."""
    raw = os.fspath(source)
    try:
        st = os.lstat(raw)
    except (OSError, ValueError):
        return None
    head, name = os.path.split(raw)
    if stat.S_ISLNK(st.st_mode) or stat.S_ISDIR(st.st_mode) or name in ("", ".", ".."):
        return os.path.abspath(raw), os.path.realpath(raw), os.path.isdir(raw)
    if head not in real_dirs:
        real_dirs[head] = os.path.realpath(head or os.curdir)
    return os.path.abspath(raw), os.path.join(real_dirs[head], name), False


def _overlap(
    out_forms: tuple[str, str], source: tuple[str, str, bool], replaces: bool
) -> str | None:
    """:func:`in_place_problem` for an output and an input given in both forms."""
    for o, s in zip(out_forms, source[:2], strict=True):
        if o == s:
            return "is"
        if replaces and _below(s, o):
            return "contains"
        if source[2] and _below(o, s):
            return "lies inside"
    return None


def in_place_problem(
    out: str | os.PathLike, source: str | os.PathLike, replaces: bool = True
) -> str | None:
    """How ``out`` overlaps the input ``source`` ("is", "contains", "lies inside"), or None
    when it does not (beside it, or elsewhere, or containing it when not ``replaces``)."""
    read = _input_forms(source, {})
    return None if read is None else _overlap(_forms(out), read, replaces)


def check_not_in_place(
    out: str | os.PathLike | None,
    inputs: Iterable[str | os.PathLike | None],
    replaces: bool = True,
) -> None:
    """Refuse (one line naming both) an ``out`` that is, contains or lies inside one of
    ``inputs``; None entries, inputs that do not exist and a None ``out`` are skipped.

    ``replaces``: whether the writer replaces ``out`` whole (a dataset, a run folder, an
    export, predict's folder), deleting what it holds; False for a writer that only adds
    its report files to a folder (eval, sim, bench, calibrate ``--out``), for which an
    ``out`` containing an input is fine. Each input is compared once (duplicates are
    skipped) and each folder resolved once, so a list of every image of a dataset is cheap.
    """
    if out is None:
        return
    out_forms = _forms(out)
    seen: set[str] = set()
    real_dirs: dict[str, str] = {}
    for source in inputs:
        if source is None or os.fspath(source) in seen:
            continue
        seen.add(os.fspath(source))
        read = _input_forms(source, real_dirs)
        if read is None:
            continue  # not a path (a shipped name, "oracle", "coco"): nothing to overwrite
        problem = _overlap(out_forms, read, replaces)
        if problem is not None:
            raise DetservoError(
                f"the output {problem} the input {source}; write it elsewhere "
                "(beside the input is fine)",
                where=out,
            )


def real_folders(files: Iterable[str | os.PathLike]) -> list[Path]:
    """The folders ``files`` really live in, each once: the resolved folder of each
    file's (unique) parent, and the resolved parent of each file that is itself a link.

    Cheap for a dataset's every image: one ``realpath`` per folder, one ``lstat`` per file.
    """
    folders: dict[Path, None] = {}
    parents: set[str] = set()
    for file in files:
        parent = os.path.dirname(os.path.abspath(file))
        if parent not in parents:
            parents.add(parent)
            folders[Path(os.path.realpath(parent))] = None
        if os.path.islink(file):
            folders[Path(os.path.realpath(file)).parent] = None
    return list(folders)


def dataset_folders(dataset) -> list[Path]:
    """A loaded canonical dataset (:class:`detservo.datasets.canonical.Dataset`) as
    inputs: its folder and the folders its images really live in (:func:`real_folders`)."""
    images = (split.image_path(i) for split in dataset.splits.values() for i in range(len(split)))
    return [Path(dataset.root), *real_folders(images)]


def dataset_inputs(root: str | os.PathLike | None) -> list[Path]:
    """The canonical dataset at ``root`` as inputs (:func:`dataset_folders`). A folder
    that is not a readable dataset is only itself: the command that reads it says what
    is wrong with it."""
    if root is None:
        return []
    root = Path(root)
    if not (root / "dataset.yaml").is_file():
        return [root]
    from detservo.datasets.canonical import load

    try:
        return dataset_folders(load(root))
    except DetservoError:
        return [root]


def check_writable(path: str | os.PathLike | None, kind: str = "folder") -> None:
    """Refuse an output that cannot be written, before a command starts its work.

    ``kind``: "folder", written into (it or its nearest existing parent must take new
    entries); "file" or "new" (a file or a folder written beside it, then renamed into
    place: its parent, or that parent's nearest existing parent, must take new entries).
    Whether a folder takes new entries is probed by creating an empty temporary folder in
    it and removing it at once. None: no output asked for.
    """
    if path is None:
        return
    path = Path(path)
    if path.is_symlink() and not path.exists():
        raise DetservoError("is a broken symbolic link", where=path)
    if path.exists():
        if kind == "file" and path.is_dir():
            raise DetservoError("is a folder, not a file", where=path)
        if kind != "file" and not path.is_dir():
            raise DetservoError("exists and is not a folder", where=path)
    folder = path if kind == "folder" and path.is_dir() else path.parent
    while not (folder.exists() or folder.is_symlink()) and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise DetservoError(f"cannot be written: {folder} is not a folder", where=path)
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".detservo-write-check-", dir=folder))
    except OSError as exc:
        raise DetservoError(
            f"cannot be written: nothing can be created in {folder} ({exc.strerror})", where=path
        ) from None


def check_output(
    out: str | os.PathLike | None,
    inputs: Iterable[str | os.PathLike | None] = (),
    kind: str = "folder",
    replaces: bool = True,
) -> None:
    """:func:`check_writable` and :func:`check_not_in_place` (``replaces`` as there): the
    checks of every writer."""
    check_not_in_place(out, inputs, replaces)
    check_writable(out, kind)


def write_failure(
    exc: BaseException, out: str | os.PathLike, tmp: str | os.PathLike | None = None
) -> DetservoError | None:
    """The one-line error for ``exc`` raised while writing ``out`` (through its temporary
    ``tmp``), or None when ``exc`` is not a failed write.

    A full disk, a quota, a read-only file system or a file too large are failed writes
    whatever file they name; a refused permission is one when it names ``out``, ``tmp``,
    something inside them or one of their parents (not an input that could not be read).
    """
    if not isinstance(exc, OSError) or exc.errno is None:
        return None
    name = exc.filename
    if exc.errno not in WRITE_ONLY_ERRNOS:
        if exc.errno not in PERMISSION_ERRNOS or name is None:
            return None
        targets = [Path(os.path.abspath(p)) for p in (out, tmp) if p is not None]
        named = Path(os.path.abspath(name))
        if not any(_within(named, t) or _within(t, named) for t in targets):
            return None
    detail = exc.strerror or os.strerror(exc.errno)
    if name is not None and tmp is not None:
        named, base = os.path.abspath(name), os.path.abspath(tmp)
        if named != base and _within(Path(named), Path(base)):
            detail += f", writing {Path(os.path.relpath(named, base)).as_posix()}"
    return DetservoError(f"cannot be written ({detail}); nothing was written to it", where=out)
