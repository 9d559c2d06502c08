"""Run a command in a bubblewrap sandbox: no network, a read-only view of the system, limits.

This module knows nothing about robots, notebooks or grading: it turns a command line
into one that runs under `bubblewrap <https://github.com/containers/bubblewrap>`_
(``bwrap``, Debian/Ubuntu package ``bubblewrap``) with

* new user, PID, IPC, UTS, cgroup and **network** namespaces (no network at all),
* a file system made of read-only binds of what the command needs (the system's
  ``/usr`` and libraries, the Python installation, a few named folders) plus writable
  scratch folders given by the caller; nothing else of the host is visible,
* a cleared environment (only the variables the caller passes),
* size-limited in-memory folders (``/tmp``, the home folder, ``/dev/shm``),
* per-process limits set with ``prlimit`` (util-linux): address space, CPU seconds,
  file size, and, as root without a cgroup, the number of processes,
* when the caller is root: the command runs as the unprivileged user ``nobody``
  (``setpriv``), so it cannot write even a file that happens to be mounted.

Limits of the **whole** sandbox (all its processes together: memory including its
in-memory files, number of processes) need a cgroup: :class:`Cgroup` makes one per
sandbox, with ``systemd-run --scope`` where systemd runs (``--user`` for an ordinary
user: no set-up on a cgroup v2 system with systemd's default delegation), else directly
in a writable cgroup v2 or v1 hierarchy (root). :func:`cgroup_support` says which one
works here and, if none, why (:func:`limits_warning`). :func:`make_scratch` makes the
folder a sandbox shares with its caller, size-limited where it can be.

Use :func:`find` to learn whether a sandbox can be had here; it returns None and
:data:`INSTALL_HINT` says what to install. Docker and Podman are not used: they
need a daemon or images that a teaching machine rarely has, and bubblewrap is a
single small package.
"""

from __future__ import annotations

import functools
import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Limits", "Sandbox", "find", "INSTALL_HINT", "SandboxError", "Cgroup", "cgroup_support",
           "limits_warning", "make_scratch", "Scratch"]

INSTALL_HINT = ("bubblewrap is needed to grade submissions in isolation: "
                "`sudo apt-get install bubblewrap` (Debian/Ubuntu), `sudo dnf install bubblewrap` "
                "(Fedora). Where it cannot be installed, pass --no-sandbox to grade without "
                "isolation (grades are then not protected against hostile submissions).")

#: System folders bound read-only (those that exist). /etc is not bound whole: only the
#: files a Python process and its libraries read, never passwords or keys.
_SYSTEM_DIRS = ("/usr", "/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32", "/opt/conda")
_ETC_FILES = ("ld.so.cache", "ld.so.conf", "ld.so.conf.d", "passwd", "group", "nsswitch.conf",
              "localtime", "fonts", "mime.types", "alternatives", "matplotlibrc")
NOBODY = 65534


class SandboxError(RuntimeError):
    """The sandbox cannot be set up as asked (missing tool, a bind that would expose a secret)."""


@dataclass(frozen=True)
class Limits:
    """Resource limits of one sandbox.

    Per process (``prlimit``, always applied): ``memory_mb``: address space (RLIMIT_AS,
    MiB; an allocation beyond it raises ``MemoryError``); ``cpu_seconds``: CPU time
    (RLIMIT_CPU, s); ``file_mb``: largest file it may write (RLIMIT_FSIZE, MiB).

    Whole sandbox, all its processes together (a :class:`Cgroup`, where one can be had):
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


@dataclass(frozen=True)
class Sandbox:
    """A bubblewrap sandbox description; :meth:`wrap` turns a command into a sandboxed one.

    ``readable``: host folders or files visible read-only at the same path;
    ``writable``: host folders visible read-write at the same path (scratch);
    ``hidden``: host paths that must stay invisible — a readable bind that contains one
    of them is refused with :class:`SandboxError` (so a course folder can never be
    exposed by accident); ``env``: the whole environment of the command.
    """

    bwrap: str
    readable: tuple[str, ...] = ()
    writable: tuple[str, ...] = ()
    hidden: tuple[str, ...] = ()
    env: tuple[tuple[str, str], ...] = ()
    limits: Limits = field(default_factory=Limits)
    home: str = "/home/grader"

    def wrap(self, cmd: list[str], cwd: str | None = None, cgroup: "Cgroup | None" = None) -> list[str]:
        """``cmd`` as a bubblewrap command line (run it with any working directory).

        With ``cgroup``, the whole sandbox runs in that cgroup (its limits hold for all the
        sandbox's processes together); without, only the per-process limits hold, and, as
        root, RLIMIT_NPROC of ``nobody`` bounds the processes (of all sandboxes at once: with
        a cgroup it is not set, so that one submission's processes never count against another's).
        """
        if not cmd:
            raise ValueError("cmd must name a program")
        as_root = os.geteuid() == 0
        args = [self.bwrap, "--die-with-parent", "--new-session", "--unshare-pid", "--unshare-ipc",
                "--unshare-net", "--unshare-uts", "--unshare-cgroup-try", "--cap-drop", "ALL"]
        if as_root:
            # No user namespace (it would map only uid 0): setpriv needs these two to become
            # the host's nobody, and drops them again.
            args += ["--cap-add", "CAP_SETUID", "--cap-add", "CAP_SETGID"]
        else:
            args += ["--unshare-user"]
        for d in _SYSTEM_DIRS:
            if os.path.lexists(d):
                if os.path.islink(d):
                    args += ["--symlink", os.readlink(d), d]
                else:
                    args += ["--ro-bind", d, d]
        # /etc itself would otherwise be made 0700 by bubblewrap, unreadable to nobody.
        args += ["--perms", "0755", "--dir", "/etc"]
        for name in _ETC_FILES:
            p = os.path.join("/etc", name)
            if os.path.exists(p):
                args += ["--ro-bind", p, p]
        # The in-memory folders first: binds below them (a scratch folder under /tmp) go on top.
        tmp_bytes = str(self.limits.tmp_mb * 1024 * 1024)
        args += ["--proc", "/proc", "--dev", "/dev",
                 "--perms", "1777", "--size", tmp_bytes, "--tmpfs", "/dev/shm",
                 "--perms", "1777", "--size", tmp_bytes, "--tmpfs", "/tmp",
                 "--perms", "1777", "--size", tmp_bytes, "--tmpfs", self.home]
        binds: list[tuple[str, str]] = [("--ro-bind", os.path.realpath(p)) for p in (*_python_paths(), *self.readable)
                                        if self._visible(p)]
        binds += [("--bind", os.path.realpath(p)) for p in self.writable]
        # Parent folders that bubblewrap would create itself get mode 0700 under some umasks,
        # which would lock out the unprivileged user: create them 0755 first.
        made: set[str] = {"/", "/tmp", self.home}
        for _, p in binds:
            parents = [str(a) for a in reversed(Path(p).parents) if str(a) not in made]
            for a in parents:
                if not any(a == d or a.startswith(d + "/") for d in _SYSTEM_DIRS):
                    args += ["--perms", "0755", "--dir", a]
                made.add(a)
        for kind, p in binds:
            args += [kind, p, p]
        args.append("--clearenv")
        env = {"PATH": "/usr/local/bin:/usr/bin:/bin", "HOME": self.home, "LANG": "C.UTF-8",
               "TMPDIR": "/tmp", "PYTHONNOUSERSITE": "1", "MPLCONFIGDIR": f"{self.home}/.matplotlib"}
        env.update(dict(self.env))
        for k, v in env.items():
            args += ["--setenv", k, v]
        if cwd is not None:
            args += ["--chdir", os.path.realpath(cwd)]
        lim = self.limits
        limit_args = [f"--as={lim.memory_mb * 1024 * 1024}", f"--cpu={lim.cpu_seconds}",
                      f"--fsize={lim.file_mb * 1024 * 1024}", "--core=0"]
        args.append("--")
        if as_root:
            # Become nobody first (so RLIMIT_NPROC applies: the kernel never enforces it on
            # root), then set the limits, then run the command.
            args += ["setpriv", f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups",
                     "--inh-caps=-all", "--bounding-set=-all", "--"]
            if cgroup is None:
                limit_args.append(f"--nproc={lim.processes}")
        args += ["prlimit", *limit_args, "--", *cmd]
        return args if cgroup is None else cgroup.prefix() + args

    def _visible(self, path: str) -> bool:
        """Whether ``path`` exists; refuses a bind that would show a ``hidden`` path."""
        real = os.path.realpath(path)
        if not os.path.exists(real):
            return False
        for secret in self.hidden:
            s = os.path.realpath(secret)
            if s == real or s.startswith(real.rstrip("/") + "/"):
                raise SandboxError(f"the sandbox would expose {s} through the read-only bind of {real}; "
                                   f"keep the course folder outside {real}")
        return True


@functools.lru_cache(maxsize=1)
def _python_paths() -> tuple[str, ...]:
    """The folders this Python installation needs: its prefixes and the interpreter's home."""
    paths = {os.path.realpath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix,
                                           sys.base_exec_prefix, os.path.dirname(os.path.realpath(sys.executable)))
             if p and os.path.isdir(p)}
    paths -= {"/", "/usr"}
    # A folder inside another one is bound with it.
    return tuple(sorted(p for p in paths if not any(p.startswith(q + "/") for q in paths)))


@functools.lru_cache(maxsize=1)
def _works(bwrap: str) -> str:
    """'' when a trivial sandboxed command runs, else the error bubblewrap printed."""
    probe = Sandbox(bwrap, limits=Limits(memory_mb=512, cpu_seconds=5))
    try:
        done = subprocess.run(probe.wrap(["true"]), capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return str(exc)
    return "" if done.returncode == 0 else (done.stderr.strip() or f"exit code {done.returncode}")


def find() -> str | None:
    """Path of a working ``bwrap`` (one that can create the namespaces here), else None."""
    bwrap = shutil.which("bwrap")
    if bwrap is None or not sys.platform.startswith("linux"):
        return None
    return bwrap if not _works(bwrap) else None


def why_not() -> str:
    """A sentence saying why :func:`find` found nothing, with what to install."""
    bwrap = shutil.which("bwrap")
    if not sys.platform.startswith("linux"):
        return f"sandboxed grading needs Linux (this is {sys.platform}). " + INSTALL_HINT
    if bwrap is None:
        return INSTALL_HINT
    return (f"{bwrap} is installed but cannot create a sandbox here ({_works(bwrap)}); "
            "unprivileged user namespaces may be disabled (sysctl kernel.unprivileged_userns_clone=1). "
            + INSTALL_HINT)


def model_paths() -> list[str]:
    """Folders where labkit finds robot models (local roots and download caches) that exist."""
    home = Path.home()
    candidates = [os.environ.get("MENAGERIE_ROOT"), os.environ.get("LABKIT_SO_ARM100_ROOT"),
                  os.environ.get("MENAGERIE_CACHE_DIR") or str(home / ".cache" / "mujoco_menagerie"),
                  os.environ.get("LABKIT_CACHE_DIR") or str(home / ".cache" / "labkit")]
    return [c for c in candidates if c and os.path.isdir(c)]


# --------------------------------------------------------------------------- whole-sandbox limits

#: Joins the cgroup.procs files named before ``--``, then runs the rest: the sandbox starts inside.
_JOIN = 'while [ "$1" != -- ]; do echo $$ > "$1" || exit 125; shift; done; shift; exec "$@"'
_UNLIMITED = 1 << 62
_names = itertools.count()


def _mounts() -> list:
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
    for point, fstype, opts in _mounts():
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
    import inspect

    return ("import json\nfrom pathlib import Path\n" + inspect.getsource(_mounts) + inspect.getsource(_own_cgroups)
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
    to :meth:`Sandbox.wrap`, read :meth:`stats` when the sandbox has ended, then :meth:`close`.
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


# --------------------------------------------------------------------------- shared scratch folder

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
    for point, fstype, _ in _mounts():
        if (real == point or real.startswith(point.rstrip("/") + "/")) and len(point) >= len(best[0]):
            best = (point, fstype)
    return best[1]


def make_scratch(size_mb: int, prefix: str = "labkit-grade-", in_memory: bool | None = None) -> Scratch:
    """A new scratch folder (mode 0700) of at most ``size_mb`` MiB where that can be had.

    As root: a tmpfs of ``size_mb`` mounted on a new folder. Otherwise, with ``in_memory``
    (default: when :func:`cgroup_support` finds a way, so that the sandbox's cgroup memory
    limit bounds the folder): a folder in ``$XDG_RUNTIME_DIR`` or ``/dev/shm`` (tmpfs). Else a
    folder in the system's temporary folder, bounded only by the sandbox's per-file limit.
    """
    if not (isinstance(size_mb, int) and size_mb > 0):
        raise ValueError(f"size_mb must be a positive int, got {size_mb!r}")
    if in_memory is None:
        in_memory = cgroup_support()[0] is not None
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
