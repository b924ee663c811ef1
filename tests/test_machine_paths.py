"""No committed text file names a path of one machine: a home folder, a build or CI workspace,
a run's scratch folder, a Windows drive. Results record workspace-relative paths, comments
cite files of the repository, examples use relative paths (``--out runs/paper``).

Every ``git ls-files`` file is read but binary ones (a NUL byte in the first 8 KiB) and this
file, whose examples below are machine paths on purpose. A hit is an absolute path whose first
folder is one of :data:`FILESYSTEM_ROOTS` followed by one more name, unless it starts with one
of :data:`SYSTEM_PATHS`: the fixed paths that a program uses on every machine alike
(``/dev/null``, ``/proc/self/status``, ``/usr/bin/env``, ``/etc/os-release``,
``/usr/share/vulkan/icd.d``). A path whose first folder is none of the roots is not a real file
system's (HDF5's ``/image/rgb``, a URL's ``/blob/main/``, a ``.gitignore`` anchor, a test's
made-up ``/no/such/dir``) and passes.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: First folders of real file systems: the FHS's top level, macOS's, and the usual mount
#: points of build and CI machines and clusters.
FILESYSTEM_ROOTS = (
    "bin", "boot", "dev", "etc", "lib", "lib32", "lib64", "proc", "run", "sbin", "sys", "usr",
    "var",  # the system's own
    "home", "root", "Users",  # users' home folders (Linux, root, macOS)
    "tmp", "private",  # temporary files of one run (macOS's /private/var/folders)
    "opt", "srv", "mnt", "media", "Volumes",  # installs and mounted disks of one machine
    "work", "workspace", "workspaces", "builds", "scratch", "gpfs", "lustre", "nfs",
    # build, CI and cluster workspaces
)

#: Paths of the system that a program uses and that are the same on every machine; a path
#: under a root above that starts with none of these is a machine's.
SYSTEM_PATHS = (
    "/bin/", "/sbin/", "/usr/",  # programs and their data: /usr/bin/env, /usr/share/vulkan
    "/lib/", "/lib32/", "/lib64/",  # shared libraries
    "/etc/",  # system configuration: /etc/os-release, /etc/apt/sources.list.d, /etc/vulkan
    "/dev/",  # devices: /dev/null, /dev/shm, /dev/dri
    "/proc/", "/sys/",  # the kernel's views: /proc/self/status, /proc/cpuinfo
    "/run/",  # runtime sockets: /run/user
    "/var/lib/", "/var/cache/", "/var/log/",  # package state, caches and logs
    "/tmp/.X11-unix",  # the X server's sockets
)

_ROOTS = "|".join(sorted(map(re.escape, FILESYSTEM_ROOTS), key=len, reverse=True))
#: An absolute path under one of the roots, with at least one name after the root (``/tmp``
#: alone names no run's file); not inside a longer path or word (``a/tmp/x``, ``$tmp/x``).
POSIX_PATH = re.compile(rf"(?<![\w.$~-])/(?:{_ROOTS})/[\w.~+-][^\s`'\"()<>\[\]{{}},;]*")
#: A Windows drive path: ``C:\Users``, ``D:\\data`` (backslash escaped in source).
WINDOWS_PATH = re.compile(r"(?<![\w\\])[A-Za-z]:\\{1,2}[\w$ .-]+")


def machine_paths(text: str) -> list[tuple[int, str]]:
    """(line number, path) of every machine path in ``text``."""
    hits = []
    for number, line in enumerate(text.splitlines(), 1):
        for match in POSIX_PATH.finditer(line):
            if not match.group().startswith(SYSTEM_PATHS):
                hits.append((number, match.group()))
        hits += [(number, match.group()) for match in WINDOWS_PATH.finditer(line)]
    return hits


def _committed_text_files() -> list[Path]:
    try:
        names = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                               check=True).stdout.decode().split("\0")
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    out = []
    for name in filter(None, names):
        path = ROOT / name
        if not path.is_file() or path == Path(__file__).resolve():  # deleted; this file
            continue
        with open(path, "rb") as f:
            if b"\0" in f.read(8192):
                continue
        out.append(path)
    return out


def test_no_committed_file_names_a_machine_path():
    hits = [f"{path.relative_to(ROOT)}:{number}: {found}"
            for path in _committed_text_files()
            for number, found in machine_paths(path.read_text(errors="replace"))]
    assert hits == [], "absolute paths of one machine (make them relative, or cite the " \
        "repository's file):\n" + "\n".join(hits)


@pytest.mark.parametrize("text", [
    "see /work/shared/NOTES.md", "--out /home/alice/runs", '"directory": "/work/runs/x/y"',
    "cd /root/simgen", "open /Users/bob/data", "/tmp/pytest-of-x/run3/d", "in /opt/conda/lib",
    "/mnt/data/set", "/scratch/pose", "file:///home/alice/x.png", r"C:\Users\alice",
    r'"D:\\data\\set"', "/var/tmp/run1", "/private/var/folders/x",
])
def test_machine_paths_are_found(text: str):
    assert machine_paths(text), text


@pytest.mark.parametrize("text", [
    "#!/usr/bin/env bash", "> /dev/null 2>&1", "/dev/shm/simgen-x", "/proc/self/status",
    "/usr/bin/chromium --headless", ". /etc/os-release", "/usr/share/vulkan/icd.d",
    "f['/image/rgb']", "https://github.com/google-deepmind/mujoco/blob/main/x.py",
    "/data/", "<out>/data/pose-test0", "runs/paper/data/x", "/no/such/dir", "$tmp/d",
    "/tmp", "--out runs/paper", "results/paper-cpu/results.json", "a/tmp/x", "re:\\d",
])
def test_system_and_relative_paths_pass(text: str):
    assert machine_paths(text) == [], text
