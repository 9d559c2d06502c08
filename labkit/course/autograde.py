"""Autograde every submission on nbgrader's API, in parallel, and say why any was not graded.

Each student is graded in a worker process with its own kernel (``jobs`` at a time; the
gradebook is SQLite, whose locking serialises the few writes). A submission nbgrader
could not process is *not graded*, with its cause read from what nbgrader logged
(:func:`diagnose`: which check, which cell, what to do) or from the trusted grader's
``<notebook>.grading.json``; the whole log goes to ``<course>/.nbgrader.log``. A failure
of the machinery rather than the submission (a kernel that did not start in time, a
locked gradebook) is retried, alone, before it is reported.
"""

from __future__ import annotations

import concurrent.futures as cf
import datetime as _dt
import multiprocessing
import os
import re
import sys
import time
import warnings
from dataclasses import dataclass, field

from tqdm.auto import tqdm

from labkit.course.course import Course
from labkit.course.grades import not_graded, record_outcomes, reports, write_penalties
from labkit.course.text import clean
from labkit.grading import sandbox

__all__ = ["GradingReport", "AutogradeRun", "autograde", "diagnose", "preflight", "LOG_FILE", "RETRIES"]

#: nbgrader's log in the course root (git-ignored): workers' stderr and every failure's full log.
LOG_FILE = ".nbgrader.log"
#: How often a machinery failure is tried again, alone.
RETRIES = 2


@dataclass
class GradingReport:
    """One submission's autograde outcome: ``status`` ``"graded"`` or ``"not graded"``,
    the ``cause`` when not graded, the seconds and attempts it took, and from the trusted
    grader's report the ``flags`` (cells whose own output disagrees with the grade) and
    the ``sandbox`` it ran in."""

    student: str
    status: str
    cause: str = ""
    seconds: float = 0.0
    attempts: int = 1
    flags: list[str] = field(default_factory=list)
    sandbox: list[str] = field(default_factory=list)

    @property
    def graded(self) -> bool:
        return self.status == "graded"


@dataclass
class AutogradeRun:
    """What an autograde run did: a :class:`GradingReport` per student, warnings, the time (s)."""

    assignment: str
    reports: dict[str, GradingReport]
    notes: list[str]
    seconds: float

    @property
    def not_graded(self) -> list[GradingReport]:
        return [r for r in self.reports.values() if not r.graded]


# --------------------------------------------------------------------------- causes

#: Failures of the machinery, not of the submission: tried again.
_MACHINERY = (r"Kernel didn't respond in \d+ seconds", r"Kernel died before replying to kernel_info",
              r"Timeout waiting for kernel_info", r"Kernel didn't respond to heartbeats",
              r"database is locked", r"Address already in use", r"Kernel (?:failed to start|never started)")

_KNOWN: tuple[tuple[str, str], ...] = (
    (r"Inconsistent checksums for cell (\S+)",
     "checksum mismatch: the locked cell {0} was changed in the submission and could not be restored from "
     "the source; copy the student's answers into a fresh release notebook, put it in submitted/, autograde again"),
    (r"Cell with id '([^']+)' exists multiple times",
     "the test cell {0} appears more than once (a copied cell): delete the copy in the submitted notebook "
     "and autograde this student again"),
    (r"[Dd]uplicate grade id:? ?'?([\w-]*)",
     "the nbgrader id {0} is used by two cells (a copied cell): delete the copy in the submitted notebook "
     "and autograde this student again"),
    (r"Timeout waiting for IOPub output",
     "IOPub timeout: a cell's output did not reach the grader in time (c.Execute.iopub_timeout){cell}; "
     "autograde this student again with --jobs 1, or raise c.Execute.iopub_timeout"),
    (r"NotJSONError|Notebook does not appear to be JSON|Unreadable Notebook|is not valid under any of the given"
     r" schemas|NBFormatError|Notebook failed to validate|nbgrader metadata may be corrupted",
     "the submitted notebook is malformed (not a valid notebook or broken nbgrader metadata): ask the "
     "student for the file again (File > Download .ipynb) and collect it"),
    (r"There was an error accessing the nbgrader database",
     "the gradebook could not be read: back it up and run `nbgrader db upgrade` in the course folder"),
)

_EXC_LINE = re.compile(r"^([A-Za-z_][\w.]*(?:Error|Exception|Exit|Interrupt|Timeout)): (.+)$", re.M)


def _preview_cell(text: str) -> str:
    """The cell nbclient quoted in a timeout message, as ``" in the cell starting 'def f(...'"``."""
    m = re.search(r"preview of the cell contents:\s*-+\s*\n(.+?)\n", text, re.S)
    return f" in the cell starting {clean(m.group(1).strip(), 60)!r}" if m else ""


def diagnose(result: dict) -> tuple[str, bool]:
    """``(cause, retry)`` of a failed ``NbGraderAPI.autograde`` result (its ``log`` and ``error``):
    the cause names the check and cell and what to do; ``retry`` when the machinery failed."""
    text = "\n".join(str(result.get(k) or "") for k in ("log", "error"))
    for pattern in _MACHINERY:
        m = re.search(pattern, text)
        if m:
            return f"the grading machinery failed ({clean(m.group(0))}), not the submission", True
    for pattern, cause in _KNOWN:
        m = re.search(pattern, text)
        if m:
            return cause.format(*(clean(g) for g in m.groups()), cell=_preview_cell(text)), False
    lines = [f"{a}: {b}" for a, b in _EXC_LINE.findall(text) if "NbGraderException" not in a]
    if lines:
        return (f"{clean(lines[-1], 300)} (nbgrader's log of it is in {LOG_FILE}; fix the cause and autograde "
                "this student again)"), False
    return f"nbgrader stopped without naming a cause (its log is in {LOG_FILE})", True


# --------------------------------------------------------------------------- preflight

def preflight(course: Course, assignment: str) -> list[str]:
    """Fail before grading anyone when the grading cannot be trusted or computed here.

    Checks that the course's config wires in the trusted grader, that a sandbox is
    available (or grading without one was asked for), then judges every notebook of
    ``source/`` as if it were a submission: its own solutions must pass its tests here (a
    missing robot model would otherwise cost every student that problem). Returns warnings
    for the summary.
    """
    # heavy: nbgrader and the judge's wiring (over a second); only grading needs them
    from labkit.grading import nbgrader as gnb
    from labkit.grading.nbgrader.trusted_execute import check_source

    steps = course.nbgrader_config().Autograde.get("autograde_preprocessors", [])
    if not any(getattr(s, "__name__", str(s)).endswith("TrustedExecute") for s in steps):
        raise RuntimeError(f"{course.root / 'nbgrader_config.py'} does not call labkit.grading.nbgrader."
                           "configure(c): the students' code would run unprotected, so nothing was graded")
    notes = []
    if gnb.sandbox_mode() == "none":
        notes.append("grading WITHOUT a sandbox (--no-sandbox): submissions could read the course and "
                     "tamper with files; grades are still decided outside their kernels")
    elif sandbox.find() is None:
        raise RuntimeError(sandbox.why_not())
    paths = sorted(course.folder("source", ".", assignment).glob("*.ipynb"))
    if not paths:
        raise RuntimeError(f"no notebooks in {course.folder('source', '.', assignment)}")
    modules = course.nbgrader_config().TrustedExecute.get("graded_modules", None)
    for path in paths:
        try:
            problems = check_source(path, **({"modules": tuple(modules)} if modules else {}))
        except Exception as exc:
            problems = [f"{type(exc).__name__}: {exc}"]
        if problems:
            raise RuntimeError(f"the instructor's notebook {path.relative_to(course.root)} does not pass its own "
                               "tests on this machine, so nothing was graded:\n" + "\n".join(problems))
    return notes


# --------------------------------------------------------------------------- workers

_WORKER = {}


def _worker_init(root: str) -> None:
    """An autograde worker: grading mode, stderr to the course's log, its own nbgrader API."""
    os.environ["LABKIT_MODE"] = "grading"
    log = open(os.path.join(root, LOG_FILE), "a", encoding="utf-8")
    os.dup2(log.fileno(), 2)
    warnings.filterwarnings("ignore", module="nbgrader")
    warnings.filterwarnings("ignore", message=".*not in session.*")
    _WORKER["api"] = Course(root).api()
    _WORKER["root"] = root


def _worker_grade(assignment: str, student: str) -> tuple[str, bool, str, bool, float]:
    start = time.perf_counter()
    result = _WORKER["api"].autograde(assignment, student, force=True, create=True)
    ok = bool(result.get("success"))
    cause, retry = ("", False) if ok else diagnose(result)
    if not ok:
        stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
        with open(os.path.join(_WORKER["root"], LOG_FILE), "a", encoding="utf-8") as fh:
            fh.write(f"\n===== {stamp} autograde {assignment} {student} failed: {cause}\n"
                     f"{result.get('log') or ''}\n{result.get('error') or ''}\n")
    return student, ok, cause, retry, time.perf_counter() - start


def _pool(root, jobs: int):
    ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    return cf.ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_worker_init, initargs=(str(root),))


def autograde(course: Course, assignment: str, students=None, jobs: int | None = None,
              progress: bool = True, release=None) -> AutogradeRun:
    """``nbgrader autograde`` every (or each given) submitted student; see the module docstring.

    ``release(course, assignment)`` is called first when the gradebook does not know the
    assignment yet (it records the assignment and its cells). Backs up the gradebook, sets
    the due date, grades, then stores the late penalties computed from the final scores.
    """
    start = time.perf_counter()
    everyone = course.submitted_students(assignment)
    if students:
        missing = sorted(set(students) - set(everyone))
        if missing:
            raise ValueError(f"no submission of {assignment} from: {', '.join(missing)}")
        todo = [s for s in everyone if s in set(students)]
    else:
        todo = everyone
    if not todo:
        raise RuntimeError(f"nothing to autograde: {course.folder('submitted')} has no */{assignment}/ "
                           "(run `python3 lab.py collect DOWNLOAD` first)")
    notes = preflight(course, assignment)
    course.backup_gradebook()
    if assignment not in course.gradebook_assignments():
        if release is None:
            raise RuntimeError(f"the gradebook does not know {assignment}: run `python3 lab.py release` first")
        release(course, assignment)
    course.sync_duedate(assignment)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(todo)))
    out: dict[str, GradingReport] = {}
    retry: list[str] = []
    bar = tqdm(total=len(todo), desc=f"autograde {assignment}", unit="student", disable=not progress)
    with _pool(course.root, jobs) as pool:
        for fut in cf.as_completed([pool.submit(_worker_grade, assignment, s) for s in todo]):
            student, ok, cause, again, seconds = fut.result()
            out[student] = GradingReport(student, "graded" if ok else "not graded", cause, seconds)
            if again:
                retry.append(student)
            bar.set_postfix_str(f"{student} {seconds:.1f} s" + ("" if ok else " not graded"))
            bar.update()
    bar.close()
    for _ in range(RETRIES):
        if not retry:
            break
        with _pool(course.root, 1) as pool:
            results = list(pool.map(_worker_grade, [assignment] * len(retry), sorted(retry)))
        retry = []
        for student, ok, cause, again, seconds in results:
            r = out[student]
            r.attempts += 1
            r.seconds += seconds
            r.status, r.cause = ("graded", "") if ok else ("not graded", cause)
            if not ok and again:
                retry.append(student)
    for student, r in out.items():
        reps = reports(course, assignment, student)
        r.flags = sorted(f for rep in reps for f in rep.get("flags", []))
        r.sandbox = sorted({rep.get("sandbox", "?") for rep in reps})
        for rep in reps:
            if r.graded and rep.get("status") == "not graded":
                r.status = "not graded"
                r.cause = f"{rep.get('notebook', '')}: {rep.get('cause') or 'the grader says not graded'}"
    record_outcomes(course, assignment, [s for s, r in out.items() if r.graded],
                    {s: r.cause for s, r in out.items() if not r.graded})
    failed = not_graded(course, assignment)
    write_penalties(course, assignment, [s for s in todo if s not in failed])
    return AutogradeRun(assignment, {s: out[s] for s in todo}, notes, time.perf_counter() - start)
