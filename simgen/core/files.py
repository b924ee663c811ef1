"""Files that never look finished before they are: atomic writes and output checks.

Every output of simgen (shards, ``dataset.json``, previews, reports, checkpoints) is written
under a hidden temporary name beside its final path (:func:`partial_path`) and renamed onto
it when complete, so a crash, Ctrl-C or a killed process never leaves a file that looks
finished. A rename within one directory is atomic on POSIX file systems.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn

from simgen.core.errors import DiskFullError, ResourceError, UsageError

#: Suffix of the hidden temporary file a final file is written under.
PARTIAL_SUFFIX = ".partial"


#: Bytes a file name may hold (POSIX NAME_MAX on Linux, macOS and Windows' NTFS).
NAME_MAX = 255


def temporary_name(name: str, suffix: str) -> str:
    """``"." + name + suffix``, within :data:`NAME_MAX` bytes: a name too long for that keeps
    its first bytes and adds 12 hex digits of its sha256, so every legal output name has a
    temporary name (distinct for distinct names) beside it."""
    full = "." + name + suffix
    if len(os.fsencode(full)) <= NAME_MAX:
        return full
    tag = "~" + hashlib.sha256(os.fsencode(name)).hexdigest()[:12]
    room = NAME_MAX - len(os.fsencode("." + tag + suffix))
    head = os.fsencode(name)[:room].decode("utf-8", "ignore")
    while len(os.fsencode("." + head + tag + suffix)) > NAME_MAX:  # surrogate escapes
        head = head[:-1]
    return "." + head + tag + suffix


def partial_path(path: str | os.PathLike, suffix: str = "") -> Path:
    """The hidden temporary name ``path`` is written under: ``dir/.name.partial`` (then
    ``suffix``), shortened to fit :data:`NAME_MAX` bytes (:func:`temporary_name`)."""
    path = Path(path)
    return path.with_name(temporary_name(path.name, PARTIAL_SUFFIX + suffix))


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path to write ``path``'s content to; rename it onto ``path`` when
    the block succeeds, delete it when the block raises.

    Args:
        path: the final file.
        suffix: added to the temporary name, for writers that choose the format from the
            extension (``".png"`` for matplotlib).
    """
    path = Path(path)
    tmp = partial_path(path, suffix)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write a text file through a temporary name and a rename."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json_atomic(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented JSON through a temporary name and a rename."""
    write_text_atomic(path, json.dumps(obj, indent=2) + "\n")


def sha256_file(path: str | os.PathLike, block: int = 1 << 20) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(block):
            digest.update(chunk)
    return digest.hexdigest()


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_output(path: str | os.PathLike, flag: str = "--out", *, force: bool = False,
                 inputs: Iterable[str | os.PathLike] = (), what: str = "a file",
                 replaceable: bool = False) -> Path:
    """Refuse an output file before any work: the one check every ``--out``, ``--json``,
    ``--plot`` and ``--images`` file goes through.

    Refused, each with one line naming the flag and the path: a directory; a missing parent
    folder; a folder that cannot be written (read-only, no permission); one of the command's
    ``inputs`` (the same file under any name: a checkpoint, a dataset's ``dataset.json`` or
    shard), even with ``--force``; a file inside an input dataset's folder
    (:func:`check_outside`); an existing file without ``force`` (unless
    ``replaceable``: a file the command itself wrote before).

    Args:
        path: the output file.
        flag: the flag that named it, for the message.
        force: the user asked to overwrite an existing file.
        inputs: files the command reads.
        what: what an existing file holds, for the message.
        replaceable: an existing file may be replaced without ``force``.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        UsageError: naming the path and the remedy.
        ResourceError: the folder cannot be written.
    """
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{flag} {path} is a directory; name the file to write")
    if not path.parent.is_dir():
        raise UsageError(f"{flag} {path}: there is no folder {path.parent}; create it or "
                         f"choose another {flag}")
    if not os.access(path.parent, os.W_OK):  # before any work, not after it
        read_only = os.statvfs(path.parent).f_flag & os.ST_RDONLY
        reason = "read-only file system" if read_only else "permission denied"
        raise ResourceError(f"{flag} {path}: cannot write in {path.parent} ({reason}); "
                            f"choose another {flag}")
    inputs = list(inputs)
    for source in inputs:
        if _same_file(path, Path(source)):
            raise UsageError(f"{flag} {path} is {Path(source)}, which this command reads; "
                             f"choose another {flag}")
    check_outside(path, flag, inputs)
    if path.exists() and not (force or replaceable):
        raise UsageError(f"{flag} {path} already holds {what}; add --force to overwrite it, "
                         f"or choose another {flag}")
    return path


def dataset_folders(inputs: Iterable[str | os.PathLike]) -> list[Path]:
    """The dataset folders among a command's inputs: folders holding a ``dataset.json``, and
    the folders of the ``dataset.json`` files and shards given (resolved)."""
    folders = []
    for source in map(Path, inputs):
        if source.is_dir() and (source / "dataset.json").is_file():
            folders.append(source.resolve())
        elif source.name == "dataset.json" or (source.suffix == ".h5" and (
                source.parent / "dataset.json").is_file()):
            folders.append(source.resolve().parent)
    return list(dict.fromkeys(folders))


def check_outside(path: str | os.PathLike, flag: str,
                  inputs: Iterable[str | os.PathLike]) -> None:
    """Refuse an output (file or folder) that is an input dataset's folder or lies inside one:
    a command never writes among the data it reads (a dataset folder holds only what its
    writer put there, which every reader checks).

    Raises:
        UsageError: naming the flag, the output and the dataset.
    """
    out = Path(path).absolute().resolve()
    for folder in dataset_folders(inputs):
        if out == folder or folder in out.parents:
            where = "is" if out == folder else "is inside"
            raise UsageError(f"{flag} {path} {where} the dataset folder {folder}, which this "
                             f"command reads; choose a {flag} outside it")


def dataset_files(path: str | os.PathLike) -> list[Path]:
    """The files a reader of dataset (or shard) ``path`` reads: its ``dataset.json`` and every
    shard in the folder (the inputs :func:`check_output` protects)."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        return []
    return [p for p in path.iterdir() if p.name == "dataset.json" or p.suffix == ".h5"]


def os_error_message(error: OSError, path: str | os.PathLike | None = None) -> str:
    """One line for a failed write or read: what, where, and what to do.

    Args:
        error: the OSError (read-only file system, permission denied, ENOSPC, ...).
        path: the file concerned, when the error does not name it.
    """
    where = path if path is not None else (error.filename or "")
    reason = error.strerror or str(error).strip().splitlines()[0] or type(error).__name__
    remedy = {
        errno.EROFS: "the file system is read-only: choose another output folder",
        errno.EACCES: "permission denied: choose a folder you can write, or fix its permissions",
        errno.EPERM: "not permitted: choose a folder you can write",
        errno.ENOSPC: "no space left: free space or choose another output folder",
        errno.EDQUOT: "disk quota exceeded: free space or choose another output folder",
        errno.EISDIR: "a directory is in the way: name a file",
        errno.ENOTDIR: "a file is in the way of a folder: choose another path",
    }.get(error.errno, "")
    then = f"; {remedy}" if remedy else ""
    return f"{where}: {reason}{then}"


@contextmanager
def output_file(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """:func:`atomic_path` for a command's output: an OS error while writing (read-only file
    system, permission denied, a full disk) becomes one line and leaves nothing under either
    name.

    Raises:
        ResourceError: the OS error, as :func:`os_error_message` words it.
    """
    path = Path(path)
    try:
        with atomic_path(path, suffix) as tmp:
            yield tmp
    except OSError as e:
        raise ResourceError(os_error_message(e, path)) from None


def refuse_existing(path: str | os.PathLike, what: str, resumable: bool = False) -> NoReturn:
    """Raise the one wording of "an existing output is never overwritten without --force".

    ``"<path> already holds <what>; add --force to overwrite it[ or --resume to finish it],
    or choose another --out"``.

    Args:
        path: the output in the way.
        what: what it holds, e.g. ``"a dataset"``.
        resumable: the command also takes ``--resume`` to finish what is there.

    Raises:
        UsageError: always.
    """
    resume = " or --resume to finish it" if resumable else ""
    raise UsageError(f"{path} already holds {what}; add --force to overwrite it{resume}, "
                     "or choose another --out")


def megabytes(n: float) -> str:
    """``12.3 MB``: a byte count for a message."""
    return f"{n / 1e6:.1f} MB"


def free_bytes(path: str | os.PathLike) -> int:
    """Free bytes on the file system that holds ``path`` (or its nearest existing parent)."""
    path = Path(path).absolute()
    while not path.exists():
        path = path.parent
    return shutil.disk_usage(path).free


def require_space(path: str | os.PathLike, needed: int, what: str) -> None:
    """Refuse up front when the disk clearly cannot hold ``needed`` more bytes at ``path``.

    Raises:
        DiskFullError: naming the path, the bytes needed and free.
    """
    free = free_bytes(path)
    if needed > free:
        raise DiskFullError(f"not enough space for {what} in {path}: it needs "
                            f"about {megabytes(needed)}, {megabytes(free)} are free; free space "
                            "or choose another --out")


class GuardedFile:
    """A binary file for HDF5 (``h5py.File(GuardedFile(path), "w")``) that survives a full disk.

    HDF5 cannot close a file whose writes fail (h5py raises, then the process crashes at exit).
    This file object remembers the first failed write (``ENOSPC``, ``EDQUOT``, ``EIO``) and
    swallows every later one, so HDF5 always closes cleanly; its owner calls :meth:`check`
    after each step and deletes the file. Bytes written are those of HDF5's own ``sec2``
    driver (the tests compare them).
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        # Unbuffered: a failed write surfaces in write(), not later in a seek that flushes.
        self._f = open(self.path, "w+b", buffering=0)  # noqa: SIM115 - closed by close()
        self.error: OSError | None = None
        self._size = 0

    def write(self, data) -> int:
        view = memoryview(data).cast("B")
        if self.error is None:
            try:
                done = 0
                while done < len(view):  # a raw write may take part of the buffer
                    done += self._f.write(view[done:])
            except OSError as e:
                self.error = e
                self._f.seek(len(view) - done, os.SEEK_CUR)  # HDF5 expects the position on
        else:
            self._f.seek(len(view), os.SEEK_CUR)
        return len(view)

    def truncate(self, size: int | None = None) -> int:
        if self.error is None:
            try:
                return self._f.truncate(size)
            except OSError as e:
                self.error = e
        return self._f.tell() if size is None else size

    def flush(self) -> None:
        if self.error is None:
            try:
                self._f.flush()
            except OSError as e:
                self.error = e

    def read(self, size: int = -1) -> bytes:
        return self._f.read(size)

    def readinto(self, buffer) -> int:
        return self._f.readinto(buffer)

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._f.seek(offset, whence)

    def tell(self) -> int:
        return self._size if self._f.closed else self._f.tell()

    def close(self) -> None:
        if not self._f.closed:
            self._size = self._f.seek(0, os.SEEK_END)
            try:
                self._f.close()
            except OSError as e:
                self.error = self.error or e

    def check(self, expected: int | None = None, remedy: str = "") -> None:
        """Raise :class:`DiskFullError` if a write failed.

        Args:
            expected: bytes the finished file would have taken (for the message).
            remedy: what to run once space is freed.
        """
        if self.error is None:
            return
        e = self.error
        # What will be free once the owner removes this partial file (its blocks included).
        held = self.path.stat().st_blocks * 512 if self.path.exists() else 0
        free = free_bytes(self.path) + held
        need = f"it needs about {megabytes(expected)}, " if expected else ""
        reason = "no space left" if e.errno in (errno.ENOSPC, errno.EDQUOT) else e.strerror
        final = self.path.with_name(self.path.name.lstrip(".").removesuffix(PARTIAL_SUFFIX))
        then = f"; {remedy}" if remedy else ""
        raise DiskFullError(f"{reason} writing {final}: {need}{megabytes(free)} free with the "
                            f"partial file removed{then}")


class PartialFile:
    """A file being written under its partial name (:func:`partial_path`), through a
    :class:`GuardedFile`, so that a full disk ends in :class:`DiskFullError`, not a crash.

    The one shape of a shard being written (:class:`simgen.core.shards.ShardWriter`, the corrupted
    copy of :mod:`simgen.corrupt.dataset`): :meth:`finalize` completes the file, renames it onto
    its final name and returns its sha256; :meth:`abort` (also on leaving a ``with`` block)
    closes and deletes the partial file. Subclasses write through :attr:`guard` and provide
    :meth:`_complete` (last writes, checks, close) and :meth:`_release` (close, on abort).

    Args:
        path: the final file.
    """

    #: What the DiskFullError message tells the user to run once space is freed.
    remedy = "free space, then run the same command with --resume (complete shards are kept)"

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.tmp_path = partial_path(self.path)
        self.guard: GuardedFile | None = None
        self.guard = GuardedFile(self.tmp_path)

    def expected_bytes(self) -> int | None:
        """About how many bytes the finished file takes (for a full disk's message)."""
        return None

    def check_space(self) -> None:
        """Raise :class:`DiskFullError` if a write failed (the caller then aborts)."""
        self.guard.check(self.expected_bytes(), self.remedy)

    def _complete(self) -> None:
        """Write what is left and close the file's writer (raise if it is incomplete)."""

    def _release(self) -> None:
        """Close the file's writer without completing it (safe to call twice)."""

    def finalize(self) -> str:
        """Complete the file, move it to its final name and return its sha256."""
        self._complete()
        self.guard.close()
        self.check_space()
        os.replace(self.tmp_path, self.path)
        return sha256_file(self.path)

    def abort(self) -> None:
        """Close and delete the partial file (safe to call twice, and after finalize)."""
        try:
            self._release()
        finally:
            if self.guard is not None:
                self.guard.close()
            self.tmp_path.unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.abort()
