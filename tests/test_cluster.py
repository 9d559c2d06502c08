"""Autograde on a Dask cluster: a scheduler and two workers on loopback, started here.

The same small class is graded twice: on this machine, and with ``scheduler=`` on the
cluster, where each submitted notebook's judging and kernel run happen on a worker while
nbgrader writes the gradebook here. The scores must be the same, both workers must have
graded, and the CPU must have been spent in the workers.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from labkit.course import Course, grades
from labkit.course.autograde import autograde
from labkit.course.commands import release
from labkit.grading import sandbox

distributed = pytest.importorskip("distributed")
pytestmark = [pytest.mark.slow, pytest.mark.skipif(sandbox.find() is None, reason=sandbox.why_not())]

REPO = Path(__file__).resolve().parents[1]
ASSIGNMENT = "lab2_problems"
sys.path.insert(0, str(Path(__file__).parent / "fixtures" / "submissions"))
import variants  # noqa: E402

NAMES = ["solution", "blank", "degrees", "wrong_sign"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cpu_seconds(pid: int) -> float:
    """User and system time of a process and its waited-for children (/proc/PID/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return sum(int(fields[i]) for i in (11, 12, 13, 14)) / os.sysconf("SC_CLK_TCK")


@pytest.fixture(scope="module")
def cluster():
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], cwd=REPO, **quiet)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                           "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                           "--host", "127.0.0.1"], cwd=REPO, **quiet))
        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        yield address, procs[1:]
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_a_class_graded_on_the_cluster_scores_as_graded_here(cluster, tmp_path):
    address, workers = cluster
    root = tmp_path / "course"
    root.mkdir()
    shutil.copy(REPO / "notebooks" / "nbgrader_config.py", root / "nbgrader_config.py")
    shutil.copytree(REPO / "notebooks" / "source" / ASSIGNMENT, root / "source" / ASSIGNMENT)
    course = Course(root)
    release(course, ASSIGNMENT)
    variants.write_all(root / "release" / ASSIGNMENT / "problems.ipynb",
                       REPO / "notebooks" / "source" / ASSIGNMENT / "problems.ipynb", root / "submitted", names=NAMES)
    here = autograde(course, ASSIGNMENT, jobs=2, progress=False)
    assert all(r.graded for r in here.reports.values()), here.reports
    local = {s: (r.score, r.max_score) for s, r in here.reports.items()}

    before = [_cpu_seconds(p.pid) for p in workers]
    t0 = time.monotonic()
    there = autograde(course, ASSIGNMENT, progress=False, force=True, scheduler=address)
    wall = time.monotonic() - t0
    assert all(r.graded for r in there.reports.values()), there.reports
    assert {s: (r.score, r.max_score) for s, r in there.reports.items()} == local
    table = grades.scores(course, ASSIGNMENT)
    assert {s: table[s].score for s in NAMES} == {s: local[s][0] for s in NAMES}
    graded_by = {grades.reports(course, ASSIGNMENT, s)[0].get("worker") for s in NAMES}
    with distributed.Client(address, timeout=30) as client:
        assert graded_by <= set(client.scheduler_info()["workers"])
    assert len(graded_by) == 2, graded_by  # both workers graded
    spent = [_cpu_seconds(p.pid) - b for p, b in zip(workers, before)]
    assert all(s > 1.0 for s in spent), (spent, wall)  # the CPU went to the workers
    assert any("Dask cluster" in n for n in there.notes)
