"""What one grading sandbox may use: :class:`Limits`, per process and for the whole sandbox.

Read by :class:`~labkit.grading.sandbox.bwrap.Sandbox` (the per-process limits and the size of
its in-memory folders) and :class:`~labkit.grading.sandbox.cgroups.Cgroup` (the limits of all
the sandbox's processes together).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Limits"]


@dataclass(frozen=True)
class Limits:
    """Resource limits of one sandbox.

    Per process (``prlimit``, always applied): ``memory_mb``: address space (RLIMIT_AS,
    MiB; an allocation beyond it raises ``MemoryError``); ``cpu_seconds``: CPU time
    (RLIMIT_CPU, s); ``file_mb``: largest file it may write (RLIMIT_FSIZE, MiB).

    Whole sandbox, all its processes together (a :class:`~labkit.grading.sandbox.cgroups.Cgroup`, where one can be had):
    ``sandbox_memory_mb``: resident memory plus the sandbox's in-memory files (MiB; beyond
    it the kernel's OOM killer ends a process of the sandbox, never one outside it);
    ``processes``: number of processes and threads. Without a cgroup, as root, it is
    RLIMIT_NPROC of the ``nobody`` user instead (which all sandboxes running at once share).

    In-memory folders: ``tmp_mb``: size of each of ``/tmp``, the home folder and
    ``/dev/shm`` (MiB; writing more fails with "No space left on device").
    """

    memory_mb: int = 4096
    cpu_seconds: int = 600
    file_mb: int = 64
    processes: int = 256
    tmp_mb: int = 256
    sandbox_memory_mb: int = 2048

    def __post_init__(self):
        for name in ("memory_mb", "cpu_seconds", "file_mb", "processes", "tmp_mb", "sandbox_memory_mb"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value > 0):
                raise ValueError(f"Limits.{name} must be a positive int, got {value!r}")

