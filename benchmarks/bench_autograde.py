"""Autograding throughput of the graded problems: N submissions through nbgrader.

    python benchmarks/bench_autograde.py [--n 30] [--jobs N] [--with-loop] [--keep DIR] [--no-compare]

Builds a temporary copy of the course (``notebooks/nbgrader_config.py`` and
``source/lab2_problems``), generates the release, writes ``--n`` submissions made from
it (cycling through the fixture variants of ``tests/fixtures/submissions``: the
solution, a chatty solution, the blank release and the broken ones), and times
``labkit.course.autograde.autograde`` over all of them: wall time, seconds per submission and
submissions per minute. Each submission is a fresh kernel running the whole notebook
(setup, the UR5e model load, three problems with visible and hidden tests).

The endless-loop submission is left out unless ``--with-loop`` is given: by design it
costs the 30 s cell timeout plus one 5 s check limit, whatever the machine, so it
measures the timeout settings rather than throughput.

In the same run it also times a second, unchanged run (every submission skipped), plain
``nbgrader autograde`` of the same class in a course without labkit's wiring (its kernel
decides the scores: the anchor), and the class on a local Dask cluster of two one-thread
workers (``--no-plain`` / ``--no-dask`` leave them out).

Each run grades the submissions twice, side by side: in the bubblewrap sandbox (the
default, with the per-submission limits of ``labkit.grading.nbgrader.LimitedExecute``: a
cgroup where one can be had, the size-limited scratch folder, the notebook time limit) and
with ``--no-sandbox``'s unprotected kernel, so the sandbox's overhead per submission is
measured on the same machine in the same run (``--no-compare``: sandbox only). From the
grading reports it also prints what the notebooks used against their limits: the longest
time a notebook's cells took (against ``notebook_timeout``) and the largest memory peak of a
whole sandbox (against ``sandbox_memory_mb``, where a cgroup measured it).

This is a measurement script: it prints the figures and checks the scores it got
against the fixtures' expectations, but is not part of the test suite.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "fixtures" / "submissions"))

import variants  # noqa: E402

from labkit.course import Course, grades  # noqa: E402
from labkit.course.autograde import autograde  # noqa: E402
from labkit.course.commands import release  # noqa: E402

ASSIGNMENT = "lab2_problems"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=30, help="number of submissions (default 30)")
    parser.add_argument("--jobs", type=int, default=None, help="parallel workers (default: CPU cores)")
    parser.add_argument("--with-loop", action="store_true", help="include the endless-loop submission")
    parser.add_argument("--keep", default=None, help="build the course here and keep it (default: a temp dir)")
    parser.add_argument("--no-compare", action="store_true", help="only the sandboxed run")
    parser.add_argument("--no-plain", action="store_true", help="without the plain nbgrader run")
    parser.add_argument("--no-dask", action="store_true", help="without the 2-worker local Dask cluster run")
    args = parser.parse_args()
    if "MENAGERIE_ROOT" not in os.environ and (REPO.parent / "shared" / "menagerie").is_dir():
        os.environ["MENAGERIE_ROOT"] = str(REPO.parent / "shared" / "menagerie")

    tmp = None
    if args.keep:
        root = Path(args.keep).resolve()
        root.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="bench_autograde_")
        root = Path(tmp.name)
    try:
        shutil.copy(REPO / "notebooks" / "nbgrader_config.py", root / "nbgrader_config.py")
        shutil.rmtree(root / "source", ignore_errors=True)
        shutil.rmtree(root / "submitted", ignore_errors=True)
        shutil.copytree(REPO / "notebooks" / "source" / ASSIGNMENT, root / "source" / ASSIGNMENT)
        t0 = time.perf_counter()
        course = Course(root)
        release(course, ASSIGNMENT)
        t_release = time.perf_counter() - t0

        names = [n for n in variants.VARIANTS if args.with_loop or n != "infinite_loop"]
        release_nb = root / "release" / ASSIGNMENT / "problems.ipynb"
        source_nb = REPO / "notebooks" / "source" / ASSIGNMENT / "problems.ipynb"
        copies = -(-args.n // len(names))
        ids = variants.write_all(release_nb, source_nb, root / "submitted", names, copies=copies)
        for extra in ids[args.n:]:
            shutil.rmtree(root / "submitted" / extra)
        ids = ids[:args.n]

        jobs = args.jobs or os.cpu_count() or 1
        from labkit.grading.nbgrader import SANDBOX_ENV

        walls, wrong, used = {}, [], []
        for mode in ("bubblewrap",) + (() if args.no_compare else ("none",)):
            os.environ[SANDBOX_ENV] = mode
            t0 = time.perf_counter()
            run = autograde(course, ASSIGNMENT, jobs=jobs, progress=True, release=release, force=True)
            walls[mode] = time.perf_counter() - t0
            table = grades.scores(course, ASSIGNMENT)
            for sid, report in run.reports.items():
                name = sid if sid in variants.VARIANTS else sid.rsplit("_", 1)[0]
                want = variants.VARIANTS[name]["scores"]
                if mode == "bubblewrap":
                    used += [(name, r.get("limits") or {}) for r in grades.reports(course, ASSIGNMENT, sid)]
                got = {p: v[0] for p, v in table[sid].problems.items()} if sid in table else None
                if got != want or not report.graded:
                    wrong.append(f"[{mode}] {sid}: got {got}, expected {want}")
            if mode == "bubblewrap":  # the same class again, unchanged: every submission skipped
                t0 = time.perf_counter()
                again = autograde(course, ASSIGNMENT, jobs=jobs, progress=False, release=release)
                walls["resume (unchanged)"] = time.perf_counter() - t0
                assert len(again.skipped) == len(ids), "the unchanged run graded something again"
        os.environ.pop(SANDBOX_ENV, None)
        if not args.no_plain:
            walls["plain nbgrader"] = _plain_nbgrader(root)
        if not args.no_dask:
            walls["dask, 2 workers"] = _on_dask(course, 2)
        print()
        print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores, "
              f"Python {platform.python_version()}")
        print(f"release (generate_assignment): {t_release:.1f} s")
        for mode, wall in walls.items():
            how = {"plain nbgrader": "1 process, its own kernel, no judge", "dask, 2 workers": "2 Dask workers"}.get(
                mode, f"{jobs} worker(s)")
            print(f"autograde ({mode:>18}): {len(ids)} submissions, {how}: {wall:.1f} s wall, "
                  f"{wall / len(ids):.2f} s per submission, {60 * len(ids) / wall:.1f} submissions/min")
        if "none" in walls:
            extra = (walls["bubblewrap"] - walls["none"]) * jobs / len(ids)
            print(f"sandbox overhead: {extra:+.2f} s per submission (worker time), "
                  f"{walls['bubblewrap'] / walls['none']:.2f}x the unprotected wall time")
        if used:
            lim = used[0][1]
            slowest = max(used, key=lambda u: u[1].get("seconds", 0))
            print(f"limits: whole sandbox {lim.get('whole_sandbox') or 'per process only'}, "
                  f"scratch {lim.get('scratch')}, settings {lim.get('settings')}")
            print(f"longest notebook: {slowest[1].get('seconds', 0):.1f} s ({slowest[0]}; "
                  f"limit {lim.get('settings', {}).get('notebook_timeout_s')} s)")
            peaks = [(u[1]["memory_peak_mb"], u[0]) for u in used if "memory_peak_mb" in u[1]]
            if peaks:
                print(f"largest sandbox memory peak: {max(peaks)[0]:.0f} MiB ({max(peaks)[1]}; "
                      f"limit {lim.get('settings', {}).get('sandbox_memory_mb')} MiB)")
            most = [(u[1]["processes_peak"], u[0]) for u in used if "processes_peak" in u[1]]
            if most:
                print(f"most processes and threads at once: {max(most)[0]} ({max(most)[1]}; "
                      f"limit {lim.get('settings', {}).get('processes')})")
            hits = sorted({f"{u[0]}: {', '.join(u[1]['hit'])}" for u in used if u[1].get("hit")})
            print("limits hit: " + ("; ".join(hits) if hits else "none"))
        print(f"variants: {', '.join(names)}")
        print("scores: all as expected" if not wrong else "UNEXPECTED SCORES:\n  " + "\n  ".join(wrong))
        return 1 if wrong else 0
    finally:
        if tmp is not None:
            tmp.cleanup()


def _plain_nbgrader(root: Path) -> float:
    """Plain ``nbgrader autograde`` of the same submissions in a copy of the course whose config
    wires in nothing of labkit (nbgrader's own Execute: the student's kernel decides)."""
    import subprocess

    plain = root.parent / (root.name + "-plain")
    shutil.rmtree(plain, ignore_errors=True)
    plain.mkdir()
    for name in ("source", "release", "submitted"):
        shutil.copytree(root / name, plain / name)
    shutil.copy(root / "gradebook.db", plain / "gradebook.db")
    (plain / "nbgrader_config.py").write_text(
        "c = get_config()\nc.CourseDirectory.root = %r\nc.CourseDirectory.course_id = 'bench'\n"
        "c.Execute.timeout = 30\n" % str(plain), encoding="utf-8")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "nbgrader", "autograde", ASSIGNMENT, "--force"], cwd=plain,
                   capture_output=True, check=True, env=dict(os.environ, LABKIT_MODE="grading"))
    wall = time.perf_counter() - t0
    shutil.rmtree(plain, ignore_errors=True)
    return wall


def _on_dask(course: Course, workers: int) -> float:
    """The same class on a local Dask cluster (a scheduler and ``workers`` one-thread workers)."""
    import socket
    import subprocess

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "cwd": REPO}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], **quiet)]
    try:
        procs += [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                                    "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"], **quiet)
                  for _ in range(workers)]
        import distributed

        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(workers, timeout=120)
        t0 = time.perf_counter()
        autograde(course, ASSIGNMENT, progress=True, release=release, force=True, scheduler=address)
        return time.perf_counter() - t0
    finally:
        for p in procs[::-1]:
            p.terminate()
            p.wait(30)


if __name__ == "__main__":
    sys.exit(main())
