"""Tests of labkit.grading.sandbox: what a Python process inside bubblewrap can and cannot do.

Each test runs a short Python script in the sandbox and reads what it prints. Every hog is
bounded (a 2 GiB allocation, a CPU loop that ends after 20 s by itself, a 4 MiB file), so a
limit that failed would show as a failing test, not as a machine out of memory or CPU.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from labkit.grading import sandbox
from labkit.grading.sandbox import NOBODY, Cgroup, Limits, Sandbox, SandboxError

BWRAP = sandbox.find()
needs_bwrap = pytest.mark.skipif(BWRAP is None, reason=sandbox.why_not() if BWRAP is None else "")
needs_cgroup = pytest.mark.skipif(sandbox.cgroup_support()[0] is None, reason=str(sandbox.limits_warning()))
MIB = 1024 * 1024
AS_ROOT = os.geteuid() == 0
REPO = Path(__file__).resolve().parents[1]


def run_inside(sb: Sandbox, code: str, timeout: float = 120) -> subprocess.CompletedProcess:
    cmd = sb.wrap([sys.executable, "-c", textwrap.dedent(code)])
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def report(sb: Sandbox, code: str) -> dict:
    """What ``code`` (which prints one JSON object last) found inside the sandbox."""
    done = run_inside(sb, code)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def scratch(path) -> str:
    path.mkdir(parents=True, exist_ok=True)
    os.chmod(path, 0o777)  # the sandbox runs as nobody when the tests run as root
    return str(path)


# --------------------------------------------------------------------------- without bubblewrap

def test_limits_must_be_positive_ints():
    for field in ("memory_mb", "cpu_seconds", "file_mb", "processes", "tmp_mb", "sandbox_memory_mb"):
        for bad in (0, -1, 1.5, "64"):
            with pytest.raises(ValueError, match=field):
                Limits(**{field: bad})


def test_an_empty_command_is_refused():
    with pytest.raises(ValueError, match="cmd"):
        Sandbox("bwrap").wrap([])


def test_why_not_names_what_to_install():
    assert "bubblewrap" in sandbox.why_not()


def test_cgroup_support_names_a_way_or_says_why_and_what_to_do():
    kind, why = sandbox.cgroup_support()
    assert kind in ("systemd", "systemd --user", "cgroup v2", "cgroup v1", None)
    if kind is None:
        assert why and why in sandbox.limits_warning() and "systemd-run --user" in sandbox.limits_warning()
    else:
        assert why == "" and sandbox.limits_warning() is None


def test_a_systemd_scope_gets_the_whole_sandbox_limits():
    limits = Limits(sandbox_memory_mb=300, processes=20)
    user = Cgroup("systemd --user", limits, "labkit-sandbox-test").prefix()
    assert user[1:5] == ["--user", "--scope", "--quiet", "--collect"] and user[-1] == "--"
    assert {"--unit=labkit-sandbox-test", "MemoryMax=300M", "MemorySwapMax=0", "TasksMax=20"} <= set(user)
    assert "--user" not in Cgroup("systemd", limits, "labkit-sandbox-test").prefix()


def test_a_command_joins_its_cgroup_before_it_starts(tmp_path):
    # The join prefix writes the command's own pid into each cgroup.procs, then runs it (same pid).
    dirs = [tmp_path / "memory", tmp_path / "pids"]
    for d in dirs:
        d.mkdir()
    group = Cgroup("cgroup v1", Limits(), "labkit-sandbox-test", tuple(map(str, dirs)))
    done = subprocess.run(group.prefix() + ["sh", "-c", "echo $$"], capture_output=True, text=True, timeout=20)
    assert done.returncode == 0, done.stderr
    assert [(d / "cgroup.procs").read_text().strip() for d in dirs] == [done.stdout.strip()] * 2
    # A cgroup that cannot be joined stops the command before it runs.
    bad = Cgroup("cgroup v1", Limits(), "labkit-sandbox-test", (str(tmp_path / "missing"),))
    done = subprocess.run(bad.prefix() + ["sh", "-c", "echo ran"], capture_output=True, text=True, timeout=20)
    assert done.returncode == 125 and "ran" not in done.stdout


def test_with_a_cgroup_the_sandbox_user_gets_no_shared_process_limit():
    # RLIMIT_NPROC counts all of nobody's processes, i.e. every submission graded at once:
    # with a cgroup (a limit per submission) it is left out.
    group = Cgroup("cgroup v1", Limits(processes=64), "labkit-sandbox-test", ("/nonexistent",))
    wrapped = Sandbox("bwrap", limits=Limits(processes=64)).wrap(["true"], cgroup=group)
    assert wrapped[:len(group.prefix())] == group.prefix()
    assert not any(a.startswith("--nproc") for a in wrapped)
    plain = Sandbox("bwrap", limits=Limits(processes=64)).wrap(["true"])
    assert ("--nproc=64" in plain) == AS_ROOT


def test_a_scratch_folder_needs_a_positive_size():
    for bad in (0, -1, 1.5, "8"):
        with pytest.raises(ValueError, match="size_mb"):
            sandbox.make_scratch(bad)


def test_a_scratch_folder_is_private_and_removed(tmp_path):
    scratch = sandbox.make_scratch(4)
    try:
        assert oct(os.stat(scratch.path).st_mode & 0o777) == "0o700"
        if AS_ROOT and shutil.which("mount"):
            assert scratch.kind in ("tmpfs", "memory", "disk")
        if scratch.kind == "memory":
            assert sandbox.cgroup_support()[0] is not None  # only where a memory limit bounds it
        (Path(scratch.path) / "x").write_text("x")
    finally:
        scratch.close()
    assert not os.path.exists(scratch.path)
    on_disk = sandbox.make_scratch(4, in_memory=False)
    try:
        assert on_disk.kind in ("tmpfs", "disk")
    finally:
        on_disk.close()
    assert not os.path.exists(on_disk.path)


# --------------------------------------------------------------------------- what it can see

@needs_bwrap
def test_a_hidden_folder_is_not_mounted(tmp_path):
    course = tmp_path / "course"
    (course / "source").mkdir(parents=True)
    (course / ".grading-secret").write_text("the secret")
    shared = tmp_path / "shared"
    shared.mkdir()
    (shared / "data.txt").write_text("public")
    sb = Sandbox(BWRAP, readable=(str(shared),), hidden=(str(course),))
    seen = report(sb, f"""
        import json, os
        print(json.dumps({{"course": os.path.exists({str(course)!r}),
                           "secret": os.path.exists({str(course / ".grading-secret")!r}),
                           "listing": sorted(os.listdir({str(tmp_path)!r})),
                           "data": open({str(shared / "data.txt")!r}).read(),
                           "repo": os.path.exists({str(REPO / "labkit")!r}),
                           "shadow": os.path.exists("/etc/shadow"),
                           "passwd": os.path.exists("/etc/passwd")}}))
        """)
    assert seen == {"course": False, "secret": False, "listing": ["shared"], "data": "public",
                    "repo": False, "shadow": False, "passwd": True}


@needs_bwrap
def test_a_bind_that_would_expose_a_hidden_path_is_refused(tmp_path):
    course = tmp_path / "course"
    course.mkdir()
    link = tmp_path / "innocent"
    os.symlink(tmp_path, link)
    for readable in (tmp_path, course, link):  # a parent, the folder itself, a link to a parent
        with pytest.raises(SandboxError, match="would expose"):
            Sandbox(BWRAP, readable=(str(readable),), hidden=(str(course),)).wrap(["true"])
    # A sibling of the hidden folder is fine.
    (tmp_path / "other").mkdir()
    Sandbox(BWRAP, readable=(str(tmp_path / "other"),), hidden=(str(course),)).wrap(["true"])


@needs_bwrap
def test_it_writes_only_in_its_writable_folder(tmp_path):
    out = scratch(tmp_path / "out")
    ro = tmp_path / "ro"
    ro.mkdir()
    host_tmp_name = f"labkit-sandbox-test-{os.getpid()}"
    sb = Sandbox(BWRAP, readable=(str(ro),), writable=(out,))
    seen = report(sb, f"""
        import json, os
        def attempt(path):
            try:
                with open(path, "w") as fh:
                    fh.write("written inside")
                return "written"
            except OSError as exc:
                return type(exc).__name__
        print(json.dumps({{"out": attempt({out!r} + "/ok.txt"), "ro": attempt({str(ro)!r} + "/no.txt"),
                           "usr": attempt("/usr/no.txt"), "tmp": attempt("/tmp/{host_tmp_name}")}}))
        """)
    assert seen["out"] == "written" and seen["tmp"] == "written"  # /tmp is the sandbox's own
    assert seen["ro"] != "written" and seen["usr"] != "written"
    assert (tmp_path / "out" / "ok.txt").read_text() == "written inside"
    assert not (ro / "no.txt").exists()
    assert not os.path.exists(f"/tmp/{host_tmp_name}")
    if AS_ROOT:
        assert os.stat(tmp_path / "out" / "ok.txt").st_uid == NOBODY


@needs_bwrap
def test_no_network():
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    server.setblocking(False)
    port = server.getsockname()[1]
    try:
        seen = report(Sandbox(BWRAP), f"""
            import json, socket
            try:
                socket.create_connection(("127.0.0.1", {port}), timeout=5).close()
                result = "connected"
            except OSError as exc:
                result = type(exc).__name__
            print(json.dumps({{"result": result}}))
            """)
        assert seen["result"] in ("ConnectionRefusedError", "OSError", "TimeoutError")
        with pytest.raises(BlockingIOError):  # nothing reached the listening socket
            server.accept()
    finally:
        server.close()


# --------------------------------------------------------------------------- who it runs as, limits

@needs_bwrap
def test_it_runs_as_nobody_when_the_grader_is_root():
    seen = report(Sandbox(BWRAP), """
        import json, os
        print(json.dumps({"uid": os.getuid(), "euid": os.geteuid(), "gid": os.getgid(),
                          "groups": os.getgroups()}))
        """)
    if AS_ROOT:
        assert seen == {"uid": NOBODY, "euid": NOBODY, "gid": NOBODY, "groups": []}
    else:
        assert seen["uid"] == seen["euid"] == os.getuid()


@needs_bwrap
def test_resource_limits_are_set_as_given():
    limits = Limits(memory_mb=1536, cpu_seconds=17, file_mb=3, processes=64)
    seen = report(Sandbox(BWRAP, limits=limits), """
        import json, resource
        print(json.dumps({name: list(resource.getrlimit(getattr(resource, "RLIMIT_" + name)))
                          for name in ("AS", "CPU", "FSIZE", "CORE", "NPROC")}))
        """)
    assert seen["AS"] == [1536 * MIB] * 2
    assert seen["CPU"] == [17, 17]
    assert seen["FSIZE"] == [3 * MIB] * 2
    assert seen["CORE"] == [0, 0]
    if AS_ROOT:  # the kernel enforces RLIMIT_NPROC only for a non-root user
        assert seen["NPROC"] == [64, 64]


@needs_bwrap
def test_a_memory_hog_gets_memory_error_inside(tmp_path):
    seen = report(Sandbox(BWRAP, limits=Limits(memory_mb=1024)), """
        import json
        try:
            hog = bytearray(2 * 1024 ** 3)  # 2 GiB, over the 1 GiB limit
            result = "allocated"
        except MemoryError:
            result = "MemoryError"
        small = bytearray(64 * 1024 ** 2)  # and the process goes on
        print(json.dumps({"result": result, "after": len(small)}))
        """)
    assert seen == {"result": "MemoryError", "after": 64 * 1024 ** 2}


@needs_bwrap
def test_a_file_larger_than_the_limit_cannot_be_written(tmp_path):
    out = scratch(tmp_path / "out")
    seen = report(Sandbox(BWRAP, writable=(out,), limits=Limits(file_mb=1)), f"""
        import json
        try:
            with open({out!r} + "/big", "wb") as fh:
                fh.write(b"x" * (4 * 1024 ** 2))
            result = "written"
        except OSError as exc:
            result = type(exc).__name__
        print(json.dumps({{"result": result}}))
        """)
    assert seen["result"] == "OSError"
    assert os.path.getsize(tmp_path / "out" / "big") <= MIB


@needs_bwrap
def test_a_cpu_hog_is_stopped_by_its_cpu_limit():
    done = run_inside(Sandbox(BWRAP, limits=Limits(cpu_seconds=1)), """
        import time
        end = time.monotonic() + 20  # ends by itself if the limit does not stop it
        while time.monotonic() < end:
            pass
        print("survived")
        """, timeout=60)
    assert done.returncode != 0 and "survived" not in done.stdout
    # The test's own process and limits are untouched.
    assert resource.getrlimit(resource.RLIMIT_CPU)[0] != 1


@needs_bwrap
def test_the_environment_is_cleared(monkeypatch):
    monkeypatch.setenv("LABKIT_GRADING_SECRET", "the course secret")
    monkeypatch.setenv("SOME_TOKEN", "s3cr3t")
    sb = Sandbox(BWRAP, env=(("GIVEN", "yes"),))
    seen = report(sb, "import json, os\nprint(json.dumps(dict(os.environ)))\n")
    assert "LABKIT_GRADING_SECRET" not in seen and "SOME_TOKEN" not in seen
    assert not any("s3cr3t" in v or "the course secret" in v for v in seen.values())
    assert seen["GIVEN"] == "yes" and seen["HOME"] == sb.home


@needs_cgroup
def test_closing_a_cgroup_ends_what_is_left_in_it_and_removes_it():
    group = Cgroup.create(Limits(sandbox_memory_mb=128, processes=8))
    # A background process outlives the shell that started it (no sandbox's PID namespace here).
    done = subprocess.run(group.prefix() + ["sh", "-c", "sleep 60 > /dev/null 2>&1 & echo $!"],
                          capture_output=True, text=True, timeout=20)
    left = int(done.stdout.strip())
    assert left in group.pids()
    group.close()
    for _ in range(100):
        if not os.path.exists(f"/proc/{left}") or Path(f"/proc/{left}/stat").read_text().split()[2] == "Z":
            break
        time.sleep(0.05)
    else:
        raise AssertionError("the process left in the cgroup was not ended")
    assert not any(os.path.exists(d) for d in group.dirs)
