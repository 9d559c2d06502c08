"""Limits of a whole sandbox, all its processes together: one cgroup per sandbox.

:class:`Cgroup` makes one per sandbox, with ``systemd-run --scope`` where systemd runs
(``--user`` for an ordinary user: no set-up on a cgroup v2 system with systemd's default
delegation), else directly in a writable cgroup v2 or v1 hierarchy (root); its memory limit
counts the sandbox's in-memory files too. :func:`cgroup_support` says which way works here
and, if none, why; :func:`limits_warning` turns that into advice for the instructor.
:func:`mounts` reads this process's mount table (also used to place scratch folders).
"""

from __future__ import annotations

import functools
import inspect
import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from labkit.grading.sandbox.limits import Limits

__all__ = ["Cgroup", "cgroup_support", "limits_warning", "mounts"]

#: Joins the cgroup.procs files named before ``--``, then runs the rest: the sandbox starts inside.
_JOIN = 'while [ "$1" != -- ]; do echo $$ > "$1" || exit 125; shift; done; shift; exec "$@"'
_names = itertools.count()


def mounts() -> list:
    """``(mount point, file system type, super options)`` of this process's mounts."""
    out = []
    try:
        lines = Path("/proc/self/mountinfo").read_text().splitlines()
    except OSError:
        return out
    for line in lines:
        left, _, right = line.partition(" - ")
        fields, rest = left.split(), right.split()
        if len(fields) >= 5 and len(rest) >= 3:
            out.append((fields[4].replace("\\040", " "), rest[0], rest[2]))
    return out


def _own_cgroups() -> dict:
    """``{controller: cgroup path}`` of this process ("" for the cgroup v2 hierarchy)."""
    out = {}
    try:
        lines = Path("/proc/self/cgroup").read_text().splitlines()
    except OSError:
        return out
    for line in lines:
        _, ctrls, path = line.split(":", 2)
        for ctrl in (ctrls.split(",") if ctrls else [""]):
            out[ctrl] = path
    return out


def _hierarchy(ctrl: str):
    """Mount point of the cgroup hierarchy of ``ctrl`` ("" for cgroup v2), or None."""
    for point, fstype, opts in mounts():
        if (ctrl == "" and fstype == "cgroup2") or (ctrl and fstype == "cgroup" and ctrl in opts.split(",")):
            return point
    return None


def _own_limits() -> dict:
    """The memory (bytes) and process limits set on this process's own cgroup (None: none)."""
    own = _own_cgroups()
    found = {"memory": None, "pids": None}

    def read(path):
        try:
            text = Path(path).read_text().strip()
        except OSError:
            return None
        return None if text == "max" or not text.isdigit() or int(text) >= 1 << 62 else int(text)

    v2 = _hierarchy("")
    if v2 is not None and "" in own:
        base = v2 + own[""].rstrip("/")
        found = {"memory": read(base + "/memory.max"), "pids": read(base + "/pids.max")}
    for ctrl, name in (("memory", "memory.limit_in_bytes"), ("pids", "pids.max")):
        point = _hierarchy(ctrl)
        if found[ctrl] is None and point is not None and ctrl in own:
            found[ctrl] = read(point + own[ctrl].rstrip("/") + "/" + name)
    return found


def _probe_code() -> str:
    """A script that prints :func:`_own_limits` of the process it runs in, as JSON."""
    return ("import json\nfrom pathlib import Path\n" + inspect.getsource(mounts) + inspect.getsource(_own_cgroups)
            + inspect.getsource(_hierarchy) + inspect.getsource(_own_limits) + "print(json.dumps(_own_limits()))\n")


def _write(path: str, value: str) -> None:
    with open(path, "w") as fh:
        fh.write(value)


def _read_int(path: str, key: str | None = None):
    """An integer cgroup file, or the value of ``key`` in a flat-keyed one; None if unreadable."""
    try:
        text = Path(path).read_text()
    except OSError:
        return None
    if key is None:
        text = text.strip()
        return int(text) if text.isdigit() else None
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0] == key and parts[1].isdigit():
            return int(parts[1])
    return None


class Cgroup:
    """One cgroup holding a whole sandbox: memory and process limits for all its processes together.

    Make one with :meth:`create` (None where :func:`cgroup_support` finds no way here), pass it
    to :meth:`~labkit.grading.sandbox.bwrap.Sandbox.wrap`, read :meth:`stats` when the sandbox
    has ended, then :meth:`close`.
    ``kind`` is ``"systemd"`` / ``"systemd --user"`` (a transient scope made by
    ``systemd-run``), ``"cgroup v2"`` or ``"cgroup v1"`` (a folder made directly; root).
    Memory counts resident memory, the page cache the sandbox fills and its in-memory files;
    swap is not allowed. ``processes`` counts processes and threads.
    """

    def __init__(self, kind: str, limits: Limits, name: str, dirs: tuple[str, ...] = ()):
        self.kind, self.limits, self.name, self.dirs = kind, limits, name, dirs
        self._scope_dir: str | None = None

    @classmethod
    def create(cls, limits: Limits) -> "Cgroup | None":
        """A new cgroup with ``limits.sandbox_memory_mb`` and ``limits.processes``, or None."""
        kind, _ = cgroup_support()
        if kind is None:
            return None
        return cls._make(kind, limits)

    @classmethod
    def _make(cls, kind: str, limits: Limits) -> "Cgroup":
        name = f"labkit-sandbox-{os.getpid()}-{next(_names)}-{os.urandom(3).hex()}"
        if kind.startswith("systemd"):
            return cls(kind, limits, name)
        memory, pids = str(limits.sandbox_memory_mb * 1024 * 1024), str(limits.processes)
        if kind == "cgroup v2":
            d = os.path.join(_v2_parent(), name)
            os.mkdir(d)
            try:
                _write(d + "/memory.max", memory)
                if os.path.exists(d + "/memory.swap.max"):
                    _write(d + "/memory.swap.max", "0")
                _write(d + "/pids.max", pids)
            except OSError:
                os.rmdir(d)
                raise
            return cls(kind, limits, name, (d,))
        own, dirs = _own_cgroups(), []
        try:
            for ctrl in ("memory", "pids"):
                d = os.path.join(_hierarchy(ctrl) + own[ctrl].rstrip("/"), name)
                os.mkdir(d)
                dirs.append(d)
                if ctrl == "pids":
                    _write(d + "/pids.max", pids)
                    continue
                _write(d + "/memory.limit_in_bytes", memory)
                try:  # memory + swap: no swap (absent where the kernel does not account swap)
                    _write(d + "/memory.memsw.limit_in_bytes", memory)
                except OSError:
                    pass
        except OSError:
            for d in dirs:
                os.rmdir(d)
            raise
        return cls(kind, limits, name, tuple(dirs))

    def prefix(self) -> list[str]:
        """What to put before a command so that it (and all it starts) runs in this cgroup."""
        if self.kind.startswith("systemd"):
            lim = self.limits
            return [shutil.which("systemd-run") or "systemd-run", *self._user(), "--scope", "--quiet", "--collect",
                    f"--unit={self.name}", "-p", f"MemoryMax={lim.sandbox_memory_mb}M", "-p", "MemorySwapMax=0",
                    "-p", f"TasksMax={lim.processes}", "--"]
        return ["/bin/sh", "-c", _JOIN, "sh", *(d + "/cgroup.procs" for d in self.dirs), "--"]

    def _user(self) -> list[str]:
        return ["--user"] if self.kind == "systemd --user" else []

    def locate(self, pid: int) -> None:
        """Note the cgroup folder of the scope that ``pid`` runs in (systemd kinds), for :meth:`stats`."""
        if not self.kind.startswith("systemd") or self._scope_dir:
            return
        v2 = _hierarchy("")
        try:
            for line in Path(f"/proc/{pid}/cgroup").read_text().splitlines():
                _, ctrls, path = line.split(":", 2)
                if not ctrls and v2 and path.rstrip("/").endswith(self.name + ".scope"):
                    self._scope_dir = v2 + path.rstrip("/")
        except OSError:
            pass

    def _dirs(self) -> tuple[str, ...]:
        return self.dirs if self.dirs else ((self._scope_dir,) if self._scope_dir else ())

    def stats(self) -> dict:
        """What the sandbox used so far: ``memory_peak_mb``, ``oom_kills`` (processes the
        memory limit ended), ``process_limit_hits`` (forks refused), ``processes_peak`` (most
        processes and threads at once); keys the kernel does not provide are left out."""
        out = {}
        for d in self._dirs():
            peak = _read_int(d + "/memory.peak") or _read_int(d + "/memory.max_usage_in_bytes")
            if peak is not None:
                out["memory_peak_mb"] = round(peak / 1024 ** 2, 1)
            kills = _read_int(d + "/memory.events", "oom_kill")
            kills = kills if kills is not None else _read_int(d + "/memory.oom_control", "oom_kill")
            if kills is not None:
                out["oom_kills"] = kills
            hits = _read_int(d + "/pids.events", "max")
            if hits is not None:
                out["process_limit_hits"] = hits
            most = _read_int(d + "/pids.peak")
            if most is not None:
                out["processes_peak"] = most
        return out

    def pids(self) -> list[int]:
        """Processes in the cgroup now."""
        found: set[int] = set()
        for d in self._dirs():
            try:
                found.update(int(p) for p in Path(d + "/cgroup.procs").read_text().split())
            except OSError:
                pass
        return sorted(found)

    def kill(self) -> None:
        """SIGKILL every process of the sandbox (callable from any thread)."""
        if self.kind.startswith("systemd") and not self._scope_dir:
            subprocess.run([shutil.which("systemctl") or "systemctl", *self._user(), "kill", "--signal=SIGKILL",
                            self.name + ".scope"], capture_output=True, timeout=20)
            return
        for d in self._dirs():
            if os.path.exists(d + "/cgroup.kill"):
                try:
                    _write(d + "/cgroup.kill", "1")
                    continue
                except OSError:
                    pass
        for pid in self.pids():
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass

    def close(self) -> None:
        """End what is left of the sandbox and remove the cgroup."""
        if self.kind.startswith("systemd"):
            if self._scope_dir is None or os.path.isdir(self._scope_dir):
                subprocess.run([shutil.which("systemctl") or "systemctl", *self._user(), "stop",
                                self.name + ".scope"], capture_output=True, timeout=20)
            return
        deadline = time.monotonic() + 5
        while self.pids() and time.monotonic() < deadline:
            self.kill()
            time.sleep(0.05)
        for d in self.dirs:
            try:
                os.rmdir(d)
            except OSError:
                pass


def _v2_parent() -> str:
    """The cgroup v2 folder where sandbox cgroups go: this process's own cgroup, which must
    be able to hand memory and pids to children (the root cgroup, or one delegated so)."""
    return _hierarchy("") + _own_cgroups().get("", "/").rstrip("/")


def _can_enable_v2(parent: str) -> str:
    """'' when ``parent`` can give the memory and pids controllers to new children, else why."""
    try:
        avail = Path(parent + "/cgroup.controllers").read_text().split()
        enabled = Path(parent + "/cgroup.subtree_control").read_text().split()
    except OSError as exc:
        return str(exc)
    if not {"memory", "pids"} <= set(avail):
        return f"the cgroup v2 folder {parent} has no memory and pids controllers (it has: {' '.join(avail) or 'none'})"
    missing = [c for c in ("memory", "pids") if c not in enabled]
    if missing:
        try:
            _write(parent + "/cgroup.subtree_control", " ".join("+" + c for c in missing))
        except OSError as exc:
            return f"cannot enable {', '.join(missing)} for the children of {parent} ({exc.strerror})"
    return ""


@functools.lru_cache(maxsize=1)
def cgroup_support() -> tuple:
    """``(kind, "")`` of the way :class:`Cgroup` makes whole-sandbox limits here, or ``(None, why)``.

    Tried in order: ``systemd-run --scope`` (``--user`` unless root) where systemd runs;
    a cgroup v2 folder of this process that can delegate memory and pids; the cgroup v1
    memory and pids hierarchies (root). Each is checked by making a cgroup that way and
    reading its limits back: for systemd from a process started in the scope (systemd
    accepts limits for a controller it does not delegate, and silently ignores them).
    """
    if not sys.platform.startswith("linux"):
        return None, f"cgroups exist only on Linux (this is {sys.platform})"
    reasons = []
    probe = Limits(sandbox_memory_mb=64, processes=7)
    want = {"memory": 64 * 1024 * 1024, "pids": 7}
    root = os.geteuid() == 0

    def check(kind: str) -> str:
        group = None
        try:
            group = Cgroup._make(kind, probe)
            if not kind.startswith("systemd"):  # made here: read back what was written
                names = ("memory.max", "pids.max") if kind == "cgroup v2" else ("memory.limit_in_bytes", "pids.max")
                got = dict(zip(want, (_read_int(os.path.join(d, n)) for d, n in zip(group.dirs * 2, names))))
                return "" if got == want else f"{kind}: the limits did not take effect (asked {want}, read {got})"
            done = subprocess.run(group.prefix() + [sys.executable, "-I", "-c", _probe_code()],
                                  capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.SubprocessError) as exc:
            return f"{kind}: {exc}"
        finally:
            if group is not None:
                group.close()
        if done.returncode != 0:
            return f"{kind}: {(done.stderr.strip().splitlines() or ['exit code %d' % done.returncode])[-1]}"
        try:
            got = json.loads(done.stdout.strip().splitlines()[-1])
        except (ValueError, IndexError):
            return f"{kind}: unreadable probe output {done.stdout!r}"
        if got != want:
            return f"{kind}: the limits did not take effect (asked {want}, the process saw {got})"
        return ""

    if shutil.which("systemd-run") and os.path.isdir("/run/systemd/system"):
        kind = "systemd" if root else "systemd --user"
        why = check(kind)
        if not why:
            return kind, ""
        reasons.append(why)
    v2 = _hierarchy("")
    if v2 is not None and "" in _own_cgroups():
        parent = _v2_parent()
        why = _can_enable_v2(parent) if os.access(parent, os.W_OK) else f"{parent} is not writable"
        if not why:
            why = check("cgroup v2")
            if not why:
                return "cgroup v2", ""
        reasons.append(why if why.startswith("cgroup v2") else f"cgroup v2: {why}")
    own = _own_cgroups()
    points = {c: _hierarchy(c) for c in ("memory", "pids")}
    if all(points.values()) and all(c in own for c in points):
        dirs = [points[c] + own[c].rstrip("/") for c in points]
        if all(os.access(d, os.W_OK) for d in dirs):
            why = check("cgroup v1")
            if not why:
                return "cgroup v1", ""
            reasons.append(why)
        else:
            reasons.append(f"cgroup v1: {' and '.join(dirs)} not writable")
    if not reasons:
        reasons.append("no systemd and no cgroup hierarchy with the memory and pids controllers")
    return None, "; ".join(reasons)


def limits_warning() -> str | None:
    """None when whole-sandbox limits hold here, else a warning that says what holds and what to do."""
    kind, why = cgroup_support()
    if kind is not None:
        return None
    return ("the memory and process limits hold per process only, not for a submission's whole sandbox "
            f"(no cgroup could be made: {why}). A submission that starts several processes can use several "
            "times the memory limit and, graded as a non-root user, any number of processes. To get them: "
            "grade as root, or on a Linux with cgroup v2 and systemd (the default of current distributions) "
            "check that `systemd-run --user --scope -p MemoryMax=64M true` works and that "
            "/sys/fs/cgroup/user.slice/user-$UID.slice/user@$UID.service/cgroup.controllers lists "
            "memory and pids (else: `sudo systemctl edit user@.service`, add "
            "[Service] Delegate=memory pids, and log in again). Until then the folder a sandbox shares "
            "with the grader is on disk, where only each file's size is limited.")
