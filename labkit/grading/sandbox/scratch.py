"""The folder a sandbox shares with its caller, size-limited where it can be: :func:`make_scratch`.

As root it is a tmpfs of its own; otherwise, where a cgroup holds the sandbox, a folder on a
tmpfs (what the sandbox writes there counts in its memory limit); else an ordinary folder.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass

# Through the module: what cgroup support is found (or set in a test) is read at each call.
from labkit.grading.sandbox import cgroups

__all__ = ["Scratch", "make_scratch"]


@dataclass
class Scratch:
    """A scratch folder shared by the grader and a sandbox (bound writable into it).

    ``kind``: ``"tmpfs"``: a size-limited tmpfs of its own (root; writing past ``size_mb``
    fails with "No space left on device"); ``"memory"``: a folder on a tmpfs, so what the
    sandbox writes there counts in its cgroup's memory limit; ``"disk"``: an ordinary
    folder, bounded only by the per-file limit.
    """

    path: str
    kind: str
    size_mb: int | None = None

    def close(self) -> None:
        """Remove the folder (and unmount its tmpfs)."""
        if self.kind == "tmpfs":
            done = subprocess.run(["umount", self.path], capture_output=True)
            if done.returncode != 0:
                subprocess.run(["umount", "-l", self.path], capture_output=True)
        shutil.rmtree(self.path, ignore_errors=True)


def _fs_type(path: str) -> str:
    """File system type of the mount that holds ``path``."""
    real, best = os.path.realpath(path), ("", "")
    for point, fstype, _ in cgroups.mounts():
        if (real == point or real.startswith(point.rstrip("/") + "/")) and len(point) >= len(best[0]):
            best = (point, fstype)
    return best[1]


def make_scratch(size_mb: int, prefix: str = "labkit-grade-", in_memory: bool | None = None) -> Scratch:
    """A new scratch folder (mode 0700) of at most ``size_mb`` MiB where that can be had.

    As root: a tmpfs of ``size_mb`` mounted on a new folder. Otherwise, with ``in_memory``
    (default: when :func:`~labkit.grading.sandbox.cgroups.cgroup_support` finds a way, so
    that the sandbox's cgroup memory limit bounds the folder): a folder in
    ``$XDG_RUNTIME_DIR`` or ``/dev/shm`` (tmpfs). Else a folder in the system's temporary
    folder, bounded only by the sandbox's per-file limit.
    """
    if not (isinstance(size_mb, int) and size_mb > 0):
        raise ValueError(f"size_mb must be a positive int, got {size_mb!r}")
    if in_memory is None:
        in_memory = cgroups.cgroup_support()[0] is not None
    if os.geteuid() == 0 and shutil.which("mount"):
        path = tempfile.mkdtemp(prefix=prefix)
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_mb}m,mode=0700,nosuid,nodev",
                               "labkit-scratch", path], capture_output=True)
        if done.returncode == 0:
            return Scratch(path, "tmpfs", size_mb)
        os.rmdir(path)
    if in_memory:
        for base in (os.environ.get("XDG_RUNTIME_DIR"), "/dev/shm"):
            if base and os.path.isdir(base) and os.access(base, os.W_OK) and _fs_type(base) == "tmpfs":
                return Scratch(tempfile.mkdtemp(prefix=prefix, dir=base), "memory")
    return Scratch(tempfile.mkdtemp(prefix=prefix), "disk")
