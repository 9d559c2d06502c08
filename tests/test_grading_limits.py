"""Limits that hold for one submission's whole sandbox, not per process.

The attacks: several processes that each stay under the per-process memory limit, a fork
bomb, a scratch filler, a flood of error tracebacks, and cells that each use their own
cell timeout. Each test uses small limits so that it is fast, and every hog is bounded by
itself (a few hundred MiB, a few hundred processes, a few seconds), so a limit that failed
shows as a failing test, not as a machine out of memory.

The sandbox-level tests run a short Python script in :class:`~labkit.grading.sandbox.Sandbox`
inside a :class:`~labkit.grading.sandbox.Cgroup`; the notebook-level ones run a small
notebook with :class:`~labkit.grading.nbgrader.LimitedExecute` in a sandboxed kernel, as
``nbgrader autograde`` does.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import textwrap
import time

import nbformat
import pytest
from nbclient.exceptions import DeadKernelError
from nbformat.v4 import new_code_cell, new_notebook
from traitlets.config import Config

from labkit.grading import nbgrader as gnb
from labkit.grading import sandbox
from labkit.grading.sandbox import Cgroup, Limits, Sandbox

BWRAP = sandbox.find()
CGROUP_KIND, CGROUP_WHY = sandbox.cgroup_support()
needs_bwrap = pytest.mark.skipif(BWRAP is None, reason=sandbox.why_not() if BWRAP is None else "")
needs_cgroup = pytest.mark.skipif(BWRAP is None or CGROUP_KIND is None,
                                  reason=f"no whole-sandbox limits here: {CGROUP_WHY}")
MIB = 1024 * 1024


def run_in_cgroup(limits: Limits, code: str, writable=(), timeout: float = 60):
    """Run ``code`` in a sandbox inside a new cgroup: (completed process, the cgroup's stats)."""
    group = Cgroup.create(limits)
    assert group is not None
    try:
        cmd = Sandbox(BWRAP, writable=tuple(writable), limits=limits).wrap(
            [sys.executable, "-c", textwrap.dedent(code)], cgroup=group)
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        stats = group.stats()
        left = group.pids()
    finally:
        group.close()
    assert not left or done.returncode is not None
    return done, stats


def last_json(done) -> dict:
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------- the whole sandbox

@needs_cgroup
def test_three_children_are_held_to_the_submission_memory_limit():
    # Each child (150 MiB) is well under the per-process limit; the three together (450 MiB)
    # are over the sandbox's 256 MiB: some of them are ended, the total stays under the limit.
    limits = Limits(sandbox_memory_mb=256, memory_mb=1024)
    done, stats = run_in_cgroup(limits, """
        import json, subprocess, sys
        child = ("import time\\nb = bytearray(150 * 1024 * 1024)\\n"
                 "b[::4096] = b'x' * len(b[::4096])\\ntime.sleep(1.5)\\n")
        procs = [subprocess.Popen([sys.executable, "-c", child]) for _ in range(3)]
        print(json.dumps([p.wait() for p in procs]))
        """)
    codes = last_json(done)
    assert -9 in codes, f"no child was ended by the memory limit: {codes}"
    assert codes.count(0) < 3
    assert stats.get("oom_kills", 1) >= 1
    if "memory_peak_mb" in stats:
        assert stats["memory_peak_mb"] <= 256 + 1


@needs_cgroup
def test_a_fork_bomb_is_held_to_the_process_count():
    # Forks until refused (at most 300 attempts, each child sleeps 3 s and exits).
    done, stats = run_in_cgroup(Limits(processes=16), """
        import json, os, time
        children, refused = 0, None
        for _ in range(300):
            try:
                pid = os.fork()
            except OSError as exc:
                refused = exc.errno
                break
            if pid == 0:
                time.sleep(3)
                os._exit(0)
            children += 1
        print(json.dumps({"children": children, "refused": refused}))
        """)
    seen = last_json(done)
    assert seen["refused"] == errno.EAGAIN
    assert seen["children"] < 16
    assert stats.get("process_limit_hits", 1) >= 1


@needs_bwrap
def test_in_memory_folders_are_held_to_their_size(tmp_path):
    # /tmp, the home folder and /dev/shm: 2 MiB files (under the file-size limit) until refused.
    limits = Limits(tmp_mb=8)
    sb = Sandbox(BWRAP, limits=limits)
    done = subprocess.run(sb.wrap([sys.executable, "-c", textwrap.dedent("""
        import json, os
        seen = {}
        for folder in ("/tmp", os.environ["HOME"], "/dev/shm"):
            written, error = 0, None
            for i in range(16):  # 32 MiB at most
                try:
                    with open(f"{folder}/fill{i}", "wb") as fh:
                        fh.write(b"x" * (2 * 1024 * 1024))
                        fh.flush()
                        os.fsync(fh.fileno())
                    written += 2
                except OSError as exc:
                    error = exc.errno
                    break
            seen[folder] = [written, error]
        print(json.dumps(seen))
        """)]), capture_output=True, text=True, timeout=60)
    seen = last_json(done)
    assert set(seen) == {"/tmp", sb.home, "/dev/shm"}
    for folder, (written, error) in seen.items():
        assert written <= 8 and error == errno.ENOSPC, (folder, written, error)


@needs_bwrap
def test_the_shared_scratch_folder_is_held_to_its_size():
    # The folder shared with the grader (connection files, results), filled with 2 MiB files.
    scratch = sandbox.make_scratch(8)
    try:
        out = os.path.join(scratch.path, "out")
        os.mkdir(out)
        os.chmod(out, 0o777)
        if scratch.kind == "disk":
            pytest.skip(f"the scratch folder is on disk here: {sandbox.limits_warning()}")
        limits = Limits(sandbox_memory_mb=96, file_mb=4)
        code = f"""
            import json, os
            written, error = 0, None
            for i in range(64):  # 128 MiB at most
                try:
                    with open("{out}/fill%d" % i, "wb") as fh:
                        fh.write(b"x" * (2 * 1024 * 1024))
                    written += 2
                except OSError as exc:
                    error = exc.errno
                    break
            print(json.dumps([written, error]))
            """
        if scratch.kind == "tmpfs":  # root: a tmpfs of its own, writing past it fails
            done, _ = run_in_cgroup(limits, code, writable=(out,)) if CGROUP_KIND else (subprocess.run(
                Sandbox(BWRAP, writable=(out,), limits=limits).wrap([sys.executable, "-c", textwrap.dedent(code)]),
                capture_output=True, text=True, timeout=60), {})
            written, error = last_json(done)
            assert written <= 8 and error == errno.ENOSPC
        else:  # on a tmpfs, charged to the sandbox's cgroup: the filler is ended at its memory limit
            done, stats = run_in_cgroup(limits, code, writable=(out,))
            assert done.returncode != 0 or last_json(done)[1] is not None
        used = sum(os.path.getsize(os.path.join(out, f)) for f in os.listdir(out))
        assert used <= (8 if scratch.kind == "tmpfs" else 96) * MIB
    finally:
        scratch.close()
    assert not os.path.exists(scratch.path)


# --------------------------------------------------------------------------- a notebook

def execute(tmp_path, cells: list[str], **settings):
    """Run a notebook of ``cells`` as autograding does, in a sandboxed kernel.

    ``settings``: LimitedExecute traits (``timeout`` is nbgrader's per-cell one). Returns
    (the executed notebook, the limits report, seconds); an exception from the run is raised
    with the executor as its ``executor`` attribute.
    """
    c = Config()
    for key, value in settings.items():
        setattr(c.Execute if key == "timeout" else c.LimitedExecute, key, value)
    ex = gnb.LimitedExecute(config=c)
    scratch = ex._make_scratch()
    work = tmp_path / "submission"
    work.mkdir(exist_ok=True)
    try:
        runtime = os.path.join(scratch, "runtime")
        os.mkdir(runtime)
        os.chmod(runtime, 0o777)
        sb = Sandbox(BWRAP, writable=(runtime,), limits=ex.sandbox_limits())
        ex.use_sandbox(scratch, sb, {"JUPYTER_RUNTIME_DIR": runtime})
        nb = new_notebook(cells=[c if isinstance(c, dict) else new_code_cell(c) for c in cells])
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        t0 = time.monotonic()
        try:
            nb, _ = ex.preprocess(nb, {"metadata": {"path": str(work)}})
        except Exception as exc:
            exc.executor = ex
            exc.seconds = time.monotonic() - t0
            raise
        return nb, ex.limits_report(), time.monotonic() - t0
    finally:
        ex._remove_scratch()
    assert not os.path.exists(scratch)


def texts(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs)


@needs_bwrap
def test_three_sleeping_cells_hit_the_notebook_time_limit(tmp_path):
    # Each cell alone is stopped by the 3 s cell timeout (it would sleep 45 s); together they
    # would take 9 s; the notebook has 5 s: the second is stopped early, the third never runs.
    nb, report, seconds = execute(tmp_path, ["import time\ntime.sleep(45)"] * 3 + ["print('never')"],
                                  timeout=3, notebook_timeout=5)
    assert seconds < 30  # kernel start included
    assert report["seconds"] < 10  # from the first cell: 5 s, and the interrupt's answer
    first, second, third, fourth = nb.cells
    assert any(o.get("ename") == "KeyboardInterrupt" for o in first.outputs + second.outputs)
    for cell in (third, fourth):
        assert cell.execution_count is None
        assert "not run: the notebook's time limit of 5 s was used up" in texts(cell)
    assert "never" not in texts(fourth)
    assert report["hit"] == ["time"] and report["cells_not_run"]["count"] == 2
    assert any("5 s" in n and "2 cell(s) not run" in n for n in report["notes"])


@needs_bwrap
def test_a_cell_that_ignores_the_interrupt_is_ended_after_the_notebook_time(tmp_path):
    stubborn = textwrap.dedent("""
        import time
        end = time.monotonic() + 60  # ends by itself if nothing stops it
        while time.monotonic() < end:
            try:
                time.sleep(0.2)
            except KeyboardInterrupt:
                pass
        """)
    with pytest.raises(DeadKernelError) as caught:
        execute(tmp_path, [stubborn, "print('never')"], timeout=30, notebook_timeout=3, kill_grace=2)
    assert caught.value.seconds < 30  # kernel start, 3 s, 2 s grace, the kernel's end noticed
    report = caught.value.executor.limits_report()
    assert "time" in report["hit"] and report["cells_not_run"]["count"] == 1


@needs_bwrap
def test_a_flood_of_tracebacks_is_cut(tmp_path):
    # 64 KiB for the whole notebook: 60 error outputs (each a real traceback and a 4 kB
    # message: 240 kB if nothing cut them), an exception whose message alone is 2 MB (under
    # the transport's cap: it arrives, and is cut), a traceback printed to stderr 500 times,
    # then a cell that prints normally.
    cells = [
        "def deep(n):\n    return deep(n - 1) if n else 1 / 0\n"
        "for _ in range(60):\n    try:\n        deep(3)\n    except ZeroDivisionError as exc:\n"
        "        exc.args = ('y' * 4000,)\n        get_ipython().showtraceback()",
        "raise ValueError('x' * 2_000_000)",
        "import traceback\ntry:\n    deep(20)\nexcept ZeroDivisionError:\n"
        "    for _ in range(500):\n        traceback.print_exc()",
        "print('still here')",
    ]
    nb, report, _ = execute(tmp_path, cells, max_output_kb=64)
    size = len(json.dumps([c.outputs for c in nb.cells]))
    assert size < 64 * 1024 + 16 * 1024, f"{size} bytes of outputs kept"
    flood, huge, printed, last = nb.cells
    errors = [o for o in flood.outputs if o.output_type == "error"]
    assert errors and all(o.ename == "ZeroDivisionError" for o in errors)
    assert len(errors) < 60
    (error,) = [o for o in huge.outputs if o.output_type == "error"]  # the cell still failed
    assert error.ename == "ValueError" and len(error.evalue) < 3000
    assert "traceback cut" in " ".join(error.traceback)
    assert "[output cut" in texts(flood) and "[output cut" in texts(printed)
    assert texts(printed).count("ZeroDivisionError") < 500
    assert "output" in report["hit"]
    assert "still here" in texts(last) or "[output cut" in texts(last)
    # The autograded notebook written by nbgrader stays small too.
    path = tmp_path / "executed.ipynb"
    nbformat.write(nb, path)
    assert path.stat().st_size < 128 * 1024


@needs_bwrap
def test_without_a_cgroup_it_warns_or_refuses(tmp_path, monkeypatch, caplog):
    monkeypatch.setattr(sandbox.cgroups, "cgroup_support", lambda: (None, "no cgroup in this test"))
    with pytest.raises(RuntimeError, match="per process only.*no cgroup in this test.*require_sandbox_limits"):
        execute(tmp_path, ["1 + 1"], require_sandbox_limits=True)
    nb, report, _ = execute(tmp_path, ["print(6 * 7)"])
    assert "42" in texts(nb.cells[0])
    assert report["whole_sandbox"] is None and report["scratch"] in ("tmpfs", "disk")
    assert "per process only" in report["warning"] and "systemd-run --user" in report["warning"]
    assert report["warning"] in report["notes"]


@needs_cgroup
def test_the_report_names_the_memory_limit_when_a_notebook_hits_it(tmp_path):
    cells = ["import subprocess, sys\n"
             "child = 'b = bytearray(150 * 1024 * 1024)\\nb[::4096] = b\"x\" * len(b[::4096])\\n"
             "import time; time.sleep(1.5)'\n"
             "codes = [p.wait() for p in [subprocess.Popen([sys.executable, '-c', child]) for _ in range(3)]]\n"
             "print(codes)"]
    nb, report, _ = execute(tmp_path, cells, sandbox_memory_mb=320, memory_mb=1024)
    assert report["whole_sandbox"] == CGROUP_KIND
    assert "memory" in report["hit"] and report["oom_kills"] >= 1
    assert any("320 MiB" in n for n in report["notes"])


_HUGE_PRINT = """
import json, resource, sys, tempfile
from pathlib import Path
sys.path.insert(0, "tests")
import test_grading_limits as t
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
try:
    t.execute(Path(tempfile.mkdtemp()), ["print('x' * 200_000_000)", "print('after')"], timeout=10)
    ended = ""
except Exception as exc:  # the cell's answer never arrives whole: its kernel is ended
    ended = str(exc)
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"grown_mb": (after - before) / 1024, "ended": ended}))
"""


@needs_bwrap
def test_a_message_past_the_cap_is_refused_at_the_transport():
    # 200 MB in one stdout message: ZMQ drops it before the grader receives it, so the grading
    # process does not grow by its size (decoded, it would grow by several times that); the
    # cell is ended at its time limit like one that never answers (in a grading run, the
    # notebook is then run again without it).
    done = subprocess.run([sys.executable, "-c", _HUGE_PRINT], capture_output=True, text=True, timeout=240,
                          cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["grown_mb"] < 100, out
    assert "cell 0" in out["ended"], out
