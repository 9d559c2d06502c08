"""Autograde every submission on nbgrader's API, in parallel, and say why any was not graded.

Each student is graded in a worker process with its own kernel (``jobs`` at a time; the
gradebook is SQLite, whose locking serialises the few writes). A submission nbgrader
could not process is *not graded*, with its cause read from what nbgrader logged
(:func:`diagnose`: which check, which cell, what to do) or from the trusted grader's
``<notebook>.grading.json``; the whole log goes to ``<course>/.nbgrader.log``. A failure
of the machinery rather than the submission (a kernel that did not start in time, a
locked gradebook) is retried, alone, before it is reported.

A run is a batch job over the class: it holds the course's lock (one run per course, see
:meth:`~labkit.course.course.Course.exclusive`), skips the submissions graded before from
unchanged inputs (:mod:`labkit.course.resume`; ``force`` grades them again), records each
outcome as soon as it is known (so a run killed half-way loses only the submissions being
graded, and the next run finishes the class), and shows its progress as a bar in a terminal
or as one line per submission in a log (:mod:`labkit.course.progress`). Its workers get
SIGKILL when the run's process ends, however it ends, and each kernel's sandbox dies with
its worker: nothing of a killed run goes on.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import datetime as _dt
import multiprocessing
import os
import re
import signal
import sys
import time
import warnings
from dataclasses import dataclass, field

from labkit.course.course import Course
from labkit.course.grades import not_graded, record_outcomes, reports, write_penalties
from labkit.course.progress import Progress
from labkit.course.resume import InputKeys, ResumeState, reusable
from labkit.course.text import clean, number
from labkit.grading import sandbox
from labkit.grading.secret import course_secret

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
    the ``sandbox`` it ran in, its ``score`` of ``max_score``. ``skipped``: not graded again,
    its inputs unchanged since it was (:mod:`labkit.course.resume`); the rest is that grading's."""

    student: str
    status: str
    cause: str = ""
    seconds: float = 0.0
    attempts: int = 1
    flags: list[str] = field(default_factory=list)
    sandbox: list[str] = field(default_factory=list)
    score: float | None = None
    max_score: float | None = None
    skipped: bool = False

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

    @property
    def skipped(self) -> list[GradingReport]:
        return [r for r in self.reports.values() if r.skipped]

    @property
    def graded(self) -> list[GradingReport]:
        """Graded in this run (not skipped)."""
        return [r for r in self.reports.values() if r.graded and not r.skipped]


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


def _die_with(parent: int) -> None:
    """This process gets SIGKILL when ``parent`` ends (Linux's PR_SET_PDEATHSIG), so a killed
    autograde leaves no worker behind; its kernel's sandbox dies with it (bubblewrap's
    ``--die-with-parent``). Exits at once if ``parent`` is already gone."""
    with contextlib.suppress(Exception):
        # optional: Linux only, and some Python builds lack _ctypes
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:
        os._exit(1)


def _worker_init(root: str, parent: int) -> None:
    """An autograde worker: dies with the run, grading mode, stderr to the course's log, its own nbgrader API."""
    if sys.platform.startswith("linux"):
        _die_with(parent)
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


@contextlib.contextmanager
def _pool(root, jobs: int):
    """``jobs`` workers; an interrupted run (Ctrl-C) does not wait for the submissions in flight."""
    ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    pool = cf.ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_worker_init, initargs=(str(root), os.getpid()))
    try:
        yield pool
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


# --------------------------------------------------------------------------- the run

def _read_reports(course: Course, assignment: str, r: GradingReport) -> None:
    """Fill ``r`` from the trusted grader's reports: flags, sandbox, score, and not graded
    where a report says so."""
    reps = reports(course, assignment, r.student)
    r.flags = sorted(f for rep in reps for f in rep.get("flags", []))
    r.sandbox = sorted({rep.get("sandbox", "?") for rep in reps})
    if all(isinstance(rep.get("score"), (int, float)) and isinstance(rep.get("max_score"), (int, float))
           for rep in reps) and reps:
        r.score = float(sum(rep["score"] for rep in reps))
        r.max_score = float(sum(rep["max_score"] for rep in reps))
    for rep in reps:
        if r.graded and rep.get("status") == "not graded":
            r.status = "not graded"
            r.cause = f"{rep.get('notebook', '')}: {rep.get('cause') or 'the grader says not graded'}"


def _line(r: GradingReport) -> tuple[str, str]:
    """The progress line's text after the name, and the bar's shorter postfix."""
    if not r.graded:
        return f"not graded: {r.cause}", f"{r.seconds:.1f} s not graded"
    score = f"{number(r.score)}/{number(r.max_score)}" if r.score is not None else "graded"
    return f"{score}  {r.seconds:.1f} s", f"{r.seconds:.1f} s"


def _select(course: Course, assignment: str, students) -> list[str]:
    everyone = course.submitted_students(assignment)
    if students:
        missing = sorted(set(students) - set(everyone))
        if missing:
            raise ValueError(f"no submission of {assignment} from: {', '.join(missing)}")
        return [s for s in everyone if s in set(students)]
    if not everyone:
        raise RuntimeError(f"nothing to autograde: {course.folder('submitted')} has no */{assignment}/ "
                           "(run `python3 lab.py collect DOWNLOAD` first)")
    return everyone


def autograde(course: Course, assignment: str, students=None, jobs: int | None = None,
              progress: bool | str = True, release=None, force: bool = False,
              scheduler: str | None = None) -> AutogradeRun:
    """``nbgrader autograde`` every (or each given) submitted student; see the module docstring.

    Submissions graded before from unchanged inputs are skipped (:mod:`labkit.course.resume`)
    unless ``force``. ``progress``: see :class:`~labkit.course.progress.Progress` (True: a bar
    in a terminal, a line per submission elsewhere). Holds the course's lock
    (:meth:`Course.exclusive`) throughout: a second run on the course raises
    :class:`~labkit.course.course.CourseBusy` at once.

    ``release(course, assignment)`` is called first when the gradebook does not know the
    assignment yet (it records the assignment and its cells). Backs up the gradebook, sets
    the due date, grades, then stores the late penalties computed from the final scores.

    ``scheduler``: the address of a Dask scheduler whose workers judge and run the notebooks
    (:mod:`labkit.grading.nbgrader.remote`; default: Dask's ``scheduler-address`` setting where
    one is set, else this machine); ``jobs`` then defaults to the cluster's threads.
    """
    with course.exclusive("autograde"):
        if scheduler:
            from labkit.grading.nbgrader.remote import SCHEDULER_ENV  # heavy: the package loads nbgrader

            os.environ[SCHEDULER_ENV] = scheduler  # read by the grading workers this run starts
        try:
            return _autograde(course, assignment, students, jobs, progress, release, force)
        finally:
            if scheduler:
                from labkit.grading.nbgrader.remote import SCHEDULER_ENV, close_clients  # loaded above

                close_clients()
                os.environ.pop(SCHEDULER_ENV, None)


def _autograde(course, assignment, students, jobs, progress, release, force) -> AutogradeRun:
    start = time.perf_counter()
    todo = _select(course, assignment, students)
    # heavy: nbgrader (the sandbox mode is the package's setting)
    from labkit.grading.nbgrader import sandbox_mode

    keys = InputKeys(course, assignment, course_secret(course.root), sandbox_mode())
    key = {s: keys.key(s) for s in todo}
    state = ResumeState(course)
    skip = set() if force else reusable(course, assignment, key, state)
    grade = [s for s in todo if s not in skip]
    out: dict[str, GradingReport] = {}
    for s in sorted(skip):
        out[s] = GradingReport(s, "graded", skipped=True)
        _read_reports(course, assignment, out[s])
    notes = []
    if grade:
        notes = preflight(course, assignment)
        from labkit.grading.nbgrader import remote  # heavy: the package loads nbgrader

        address = remote.scheduler_address()
        if address:
            problems = remote.check_workers(address, need_sandbox=sandbox_mode() == "bubblewrap")
            if problems:
                raise RuntimeError("the Dask cluster cannot grade, so nothing was graded:\n" + "\n".join(problems))
            jobs = jobs or remote.cluster_threads(address)
            notes.append(f"graded on the Dask cluster at {address} ({jobs} at a time)")
        course.backup_gradebook()
        if assignment not in course.gradebook_assignments():
            if release is None:
                raise RuntimeError(f"the gradebook does not know {assignment}: run `python3 lab.py release` first")
            release(course, assignment)
        course.sync_duedate(assignment)
    bar = Progress(len(grade), f"autograde {assignment}", progress if grade else False)

    def finish(r: GradingReport) -> None:
        """A submission's final outcome: recorded at once (a killed run keeps it), then shown."""
        _read_reports(course, assignment, r)
        record_outcomes(course, assignment, [r.student] if r.graded else [], {} if r.graded else {r.student: r.cause})
        if r.graded:
            state.graded(assignment, r.student, key[r.student])
        else:
            state.forget(assignment, r.student)
        bar.step(clean(r.student, 40), *_line(r))

    retry: list[str] = []
    with bar:
        if grade:
            with _pool(course.root, max(1, min(jobs or os.cpu_count() or 1, len(grade)))) as pool:
                for fut in cf.as_completed([pool.submit(_worker_grade, assignment, s) for s in grade]):
                    student, ok, cause, again, seconds = fut.result()
                    out[student] = GradingReport(student, "graded" if ok else "not graded", cause, seconds)
                    if again:
                        retry.append(student)
                    else:
                        finish(out[student])
        for _ in range(RETRIES):
            if not retry:
                break
            pending, retry = sorted(retry), []
            with _pool(course.root, 1) as pool:
                for fut in cf.as_completed([pool.submit(_worker_grade, assignment, s) for s in pending]):
                    student, ok, cause, again, seconds = fut.result()
                    r = out[student]
                    r.attempts += 1
                    r.seconds += seconds
                    r.status, r.cause = ("graded", "") if ok else ("not graded", cause)
                    if again:
                        retry.append(student)
                    else:
                        finish(r)
        for student in sorted(retry):  # the machinery failed every time
            finish(out[student])
    failed = not_graded(course, assignment)
    write_penalties(course, assignment, [s for s in todo if s not in failed])
    return AutogradeRun(assignment, {s: out[s] for s in todo}, notes, time.perf_counter() - start)
