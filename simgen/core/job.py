"""Making one dataset folder, the same way for ``render`` and ``corrupt``.

A :class:`DatasetJob` owns everything about the output folder; the commands only say which
shards the dataset has and how one is made:

1. the checks, before anything is written: ``--force`` and ``--resume`` together, an output
   that is a file, an unwritable parent, an output that is one of the inputs, files in the
   folder that no simgen command wrote;
2. the lock (:class:`FolderLock`): one writer per output folder; a second one is refused with
   the holder's PID, the lock of a dead process is taken over;
3. an existing dataset: refused without ``--force``/``--resume``; ``--force`` deletes it;
   ``--resume`` keeps every finished shard of the same settings (a shard of other settings is
   refused) and, for a dataset already complete with the same settings, does nothing at all;
4. the space check (:meth:`DatasetJob.require_space`);
5. ``dataset.json`` last (:meth:`DatasetJob.finish`), once every shard is there;
6. clean-up on any error or Ctrl-C: the partial files, the lock, and the folders this job
   created if they are left empty. Finished shards stay, for ``--resume``.

Each shard being written is a :class:`simgen.core.files.PartialFile`.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from simgen.core.errors import BusyError, ResourceError, UsageError
from simgen.core.files import (
    PARTIAL_SUFFIX,
    check_outside,
    partial_path,
    refuse_existing,
    require_space,
    sha256_file,
)
from simgen.core.shards import (
    DATASET_JSON,
    SHARD_GLOB,
    read_attrs,
    shard_array_sha256s,
    write_dataset_json,
)

#: The lock of a whole output folder, and of one slice (``--shard-index I --num-shards S``).
LOCK_NAME = ".simgen.lock"
SLICE_LOCK = ".simgen-slice-{index}-of-{count}.lock"
LOCK_GLOB = ".simgen*.lock"


def _same(a: Any, b: Any) -> bool:
    """Equal once both went through JSON (tuples vs lists)."""
    return json.loads(json.dumps(a)) == json.loads(json.dumps(b))


# ---------------------------------------------------------------------------------------------
# The lock


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _pid_in(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def lock_holders(folder: str | os.PathLike) -> list[int]:
    """PIDs of the live processes that hold a lock on ``folder`` (read from its lock files)."""
    pids = {_pid_in(p) for p in Path(folder).glob(LOCK_GLOB)}
    return sorted(pid for pid in pids if pid is not None and pid != os.getpid() and _alive(pid))


class _LockFile:
    """One lock file, held with ``flock`` (the kernel drops it when its process dies, so the
    lock of a killed process is simply taken over) and holding the holder's PID."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd: int | None = None
        self.shared = False

    def acquire(self, shared: bool) -> bool:
        """Take the lock; False if another process holds it (nothing is changed then)."""
        mode = fcntl.LOCK_SH if shared else fcntl.LOCK_EX
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            try:
                fcntl.flock(fd, mode | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                return False
            except OSError as e:  # a file system without flock: the PID decides
                if e.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):
                    os.close(fd)
                    raise
                pid = _pid_in(self.path)
                if pid is not None and pid != os.getpid() and _alive(pid):
                    os.close(fd)
                    return False
            # A holder that releases unlinks the file: the one locked must still be this path.
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        if not shared:  # a shared holder leaves the PID of whoever wrote it
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        self.fd, self.shared = fd, shared
        return True

    def release(self) -> None:
        """Drop the lock; the file goes when no one else holds it (safe to call twice)."""
        if self.fd is None:
            return
        fd, self.fd = self.fd, None
        try:
            if self.shared:  # others may share it: delete only once it is ours alone
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    return
            self.path.unlink(missing_ok=True)
        finally:
            os.close(fd)


class FolderLock:
    """One writer per output folder: a whole job holds the folder's lock alone; slices of one
    dataset (``--shard-index I --num-shards S``, run at once by a batch scheduler) share it,
    each holding its own slice's lock alone.

    Args:
        folder: the output folder (it exists).
        part: (index, count) of a slice; None: the whole dataset.

    Raises:
        BusyError: on :meth:`acquire`, naming the PID(s) of the process(es) writing there.
    """

    def __init__(self, folder: Path, part: tuple[int, int] | None = None) -> None:
        self.folder = folder
        self._locks = [_LockFile(folder / LOCK_NAME)]
        if part is not None:
            self._locks.append(_LockFile(folder / SLICE_LOCK.format(index=part[0],
                                                                    count=part[1])))
        self._part = part

    def acquire(self) -> None:
        shared = self._part is not None
        if not self._locks[0].acquire(shared):
            self._refuse()
        if shared and not self._locks[1].acquire(False):
            self._refuse()

    def _refuse(self) -> None:
        self.release()
        pids = lock_holders(self.folder) or ["unknown"]
        raise BusyError(
            f"{self.folder} is being written by another simgen process (PID "
            f"{', '.join(map(str, pids))}); wait for it to finish or stop it, then run the "
            "command again (with --resume to keep its finished shards)")

    def release(self) -> None:
        for lock in reversed(self._locks):
            lock.release()


# ---------------------------------------------------------------------------------------------
# The job


@dataclass(frozen=True)
class PlannedShard:
    """One shard of a dataset as a job plans it.

    Attributes:
        name: its file name (``shard-00003.h5``).
        frames: frames it holds.
        identity: root attributes a finished shard of this request carries (its settings;
            a corrupted copy also its source's sha256), compared as JSON on ``--resume``.
    """

    name: str
    frames: int
    identity: Mapping[str, Any] = field(default_factory=dict)


def _shard_state(path: Path, shard: PlannedShard) -> str:
    """``finished`` (a complete shard of this request), ``incomplete`` (no readable shard,
    or another frame count: redone), or ``other`` (a shard of other settings)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            attrs = read_attrs(f)
            frames = f["frame"].shape[0]
    except (OSError, KeyError):
        return "incomplete"
    if not all(_same(attrs.get(k), v) for k, v in shard.identity.items()):
        return "other"
    return "finished" if frames == shard.frames else "incomplete"


def complete_dataset(out: str | os.PathLike, shards: Sequence[PlannedShard]) -> dict | None:
    """``out``'s ``dataset.json`` if it is a complete dataset of exactly these shards (names,
    frames, and the settings each shard records), else None.

    Cheap: it reads ``dataset.json`` and each shard's attributes, never the images.
    """
    path = Path(out) / DATASET_JSON
    try:
        meta = json.loads(path.read_text())
        listed = [(s["file"], s["frames"]) for s in meta["shards"]]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if listed != [(s.name, s.frames) for s in shards]:
        return None
    if all(_shard_state(Path(out) / s.name, s) == "finished" for s in shards):
        return meta
    return None


def _topmost_missing(path: Path) -> Path | None:
    """The outermost folder of ``path`` that does not exist yet (None if it exists)."""
    path = path.absolute()
    missing = None
    while not path.exists():
        missing, path = path, path.parent
    return missing


def _ours(path: Path) -> bool:
    """A file a simgen dataset job writes into its folder."""
    name = path.name
    return (name == DATASET_JSON or path.match(SHARD_GLOB) or path.match(LOCK_GLOB)
            or (name.startswith(".shard-") and name.endswith(PARTIAL_SUFFIX))
            or name == "." + DATASET_JSON + PARTIAL_SUFFIX)


class DatasetJob:
    """Makes one dataset folder; the caller writes the shards of :attr:`todo`.

    Use as a context manager::

        with DatasetJob(out, planned, force=force, resume=resume) as job:
            job.require_space(bytes_needed, "3 shard(s)")
            for shard in job.todo:
                job.finished(shard.name, write_it(shard))   # its sha256
            meta = job.finish(manifest)

    Entering runs the checks, takes the lock and clears what ``--force`` replaces; an error
    inside the block removes every partial file of :attr:`todo` (a worker's too) and the
    folders the job created if they are left empty. The lock is dropped on leaving.

    Args:
        out: the output folder.
        shards: every shard of the dataset, in order.
        force: delete an existing dataset first (a slice: only its own shards).
        resume: keep the finished shards of the same settings; a dataset already complete
            with the same settings is left as it is (:attr:`todo` is empty, :attr:`meta` holds
            its ``dataset.json``).
        part: (index, count): write only shards i with ``i % count == index``.
        inputs: datasets the command reads; the output may not be one of them.

    Raises:
        UsageError: the checks above; BusyError: another process writes there.
    """

    def __init__(self, out: str | os.PathLike, shards: Sequence[PlannedShard], *,
                 force: bool = False, resume: bool = False,
                 part: tuple[int, int] = (0, 1), inputs: Sequence[str | os.PathLike] = ()
                 ) -> None:
        self.out = Path(out)
        self.shards = list(shards)
        self.force, self.resume = force, resume
        index, count = part
        if count < 1 or not 0 <= index < count:
            raise UsageError(f"--shard-index {index} must lie in 0..{count - 1} "
                             f"(--num-shards {count})")
        self.part = part
        self.mine = [s for i, s in enumerate(self.shards) if i % count == index]
        self.inputs = [Path(p) for p in inputs]
        self.todo: list[PlannedShard] = []
        self.meta: dict | None = None  # dataset.json of a complete dataset left as it was
        self._hashes: dict[str, str] = {}
        self._arrays: dict[str, dict[str, str]] = {}
        self._lock: FolderLock | None = None
        self._created: Path | None = None

    # -- entering: checks, lock, what is there ------------------------------------------

    def __enter__(self) -> DatasetJob:
        self._check()
        if self.resume and (meta := complete_dataset(self.out, self.shards)) is not None:
            self.meta = meta
            return self
        self._created = _topmost_missing(self.out)
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            self._lock = FolderLock(self.out, None if self.part == (0, 1) else self.part)
            self._lock.acquire()
            self._take_stock()
        except BaseException:
            self._clean_up()
            raise
        return self

    def _check(self) -> None:
        out = self.out
        if self.resume and self.force:
            raise UsageError("--resume and --force contradict each other; pick one")
        for source in self.inputs:
            if out.resolve() == source.resolve():
                raise UsageError(f"output {out} is the input dataset; the command writes a new "
                                 "dataset (choose another --out)")
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out {out} exists and is not a directory; choose another --out")
        check_outside(out, "--out", self.inputs)
        if self.part != (0, 1) and not out.absolute().parent.is_dir():
            # Slices write one dataset from many nodes: its folder's parent must be one they
            # all see. A slice creating it would write a dataset of its own on its node.
            raise UsageError(f"--out {out}: the folder {out.absolute().parent} does not exist "
                             "here; slices (--num-shards > 1) write into a folder every task "
                             "sees: create it on the shared file system, or mount it on this "
                             "node")
        parent = out
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir():
            raise UsageError(f"cannot write {out}: {parent} is not a directory; "
                             "choose another --out")
        if not os.access(parent, os.W_OK | os.X_OK):  # the OS's refusal, not the user's input
            read_only = os.statvfs(parent).f_flag & os.ST_RDONLY
            reason = "read-only file system" if read_only else "permission denied"
            raise ResourceError(f"cannot write {out} in {parent} ({reason}); "
                                "choose another --out")

    def _take_stock(self) -> None:
        """Refuse, clear or keep what the folder holds; fill :attr:`todo`."""
        out = self.out
        present = sorted(out.iterdir())
        foreign = [p.name for p in present if not _ours(p)]
        if foreign:
            raise UsageError(
                f"output {out} holds files that are not a simgen dataset "
                f"({', '.join(foreign[:3])}{', ...' if len(foreign) > 3 else ''}); "
                "refusing to write there: choose another --out")
        has_json = (out / DATASET_JSON).exists()
        existing = [s for s in self.mine if (out / s.name).exists()]
        whole = self.part == (0, 1)
        if self.force:
            if whole:
                victims = [p for p in present if not p.match(LOCK_GLOB)]
            else:  # a slice clears only its own shards: others may be writing theirs
                victims = [p for s in self.mine for p in (out / s.name, partial_path(out / s.name))]
                victims.append(out / DATASET_JSON)
            for p in victims:
                p.unlink(missing_ok=True)
        elif not self.resume and (has_json or existing):
            what = ("a dataset" if has_json
                    else f"{len(existing)} shard(s) of an interrupted run")
            refuse_existing(out, what, resumable=True)
        kept = []
        if self.resume:
            for shard in existing:
                state = _shard_state(out / shard.name, shard)
                if state == "other":
                    raise UsageError(
                        f"{out / shard.name} was made with other settings; use --force to "
                        f"make {out} anew or the original flags with --resume")
                if state == "finished":
                    kept.append(shard)
        self.todo = [s for s in self.mine if s not in kept]
        for shard in self.todo:
            partial_path(out / shard.name).unlink(missing_ok=True)
        if self.todo:  # about to change: no longer a complete dataset
            (out / DATASET_JSON).unlink(missing_ok=True)

    def require_space(self, needed: int, what: str) -> None:
        """Refuse when the disk clearly cannot hold ``needed`` more bytes (DiskFullError)."""
        require_space(self.out, needed, what)

    # -- writing ------------------------------------------------------------------------

    def finished(self, name: str, sha256: str, arrays: Mapping[str, str] | None = None) -> None:
        """Record that shard ``name`` is finished under its final name, with this sha256 (and
        its datasets' sha256s, :attr:`simgen.core.shards.ShardWriter.arrays`, if known)."""
        self._hashes[name] = sha256
        if arrays:  # in name order, as a shard read back gives them (dataset.json's bytes)
            self._arrays[name] = dict(sorted(arrays.items()))

    def finish(self, manifest: Mapping[str, Any]) -> dict | None:
        """Write ``dataset.json`` if every shard is there; return it (None: other slices'
        shards are still missing).

        Args:
            manifest: its keys besides ``shards``, ``frames`` and ``schema_version`` (see
                :func:`simgen.core.shards.write_dataset_json`).

        Only the shards this job did not write itself (kept by ``--resume``, or written by
        other slices) are read again to hash them; so are the datasets of a shard whose writer
        did not hash them (each entry's ``arrays``: name -> sha256 of its C-order bytes).
        """
        if self.meta is not None:
            return self.meta
        entries = []
        for shard in self.shards:
            path = self.out / shard.name
            if not path.exists():
                return None
            entries.append({"file": shard.name, "frames": shard.frames,
                            "sha256": self._hashes.get(shard.name) or sha256_file(path),
                            "arrays": (self._arrays.get(shard.name)
                                       or shard_array_sha256s(path))})
        self.meta = write_dataset_json(self.out, manifest, entries)
        return self.meta

    # -- leaving: clean-up --------------------------------------------------------------

    def __exit__(self, kind, error, traceback) -> None:
        if error is not None:
            for shard in self.todo:
                partial_path(self.out / shard.name).unlink(missing_ok=True)
        self._clean_up()

    def _clean_up(self) -> None:
        """Drop the lock; remove the folders this job created where they are left empty."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None
        if self._created is None:
            return
        top, path = self._created, self.out.absolute()
        while True:
            try:
                path.rmdir()  # only an empty folder: nothing of anyone else's goes
            except OSError:
                break
            if path == top:
                break
            path = path.parent
