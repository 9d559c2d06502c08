"""The trusted side of grading: plan the checks, judge the harvested numbers, report.

Nothing here runs submission code. :func:`plan_notebook` reads the *instructor's* notebook
(``source/``): it runs the locked, non-solution cells and each graded test cell with the
checks in planning mode, so each check records which function it tests, the problem
object (reference, comparison, known mistakes), the exact arguments — hidden
configurations drawn from a secret of this one submission — and the rules. It also
records what every course cell is (by grade id and code), so that the roles of a
submission's cells come from the instructor's notebook, never from the submission's own
metadata or tags. The submission then runs in a sandbox whose only way back is plain JSON
numbers (:mod:`labkit.grading.harvest`); :func:`judge_notebook` turns those into verdicts
with the same :func:`~labkit.grading.checks.decide` a student's notebook uses, rewrites
each graded cell's output to the trusted verdict (so nbgrader's own scoring and feedback
carry it), and says where the notebook's own test output disagreed.
"""

from __future__ import annotations

import ast
import builtins
import copy
import dataclasses
import functools
import json
import os
import re
import stat
from dataclasses import dataclass, field

import nbformat

from labkit.grading import configs as _configs
from labkit.grading.checks import decide
from labkit.grading.plans import Planned, planning
from labkit.grading.problems import Verdict
from labkit.grading.results import Call, Returned
from labkit.grading.rules import SyntaxProblem, python_source, syntax_errors, violations

__all__ = ["Plan", "PlanError", "plan_notebook", "plan_file", "judge_notebook", "read_results",
           "is_test_cell", "cell_roles", "SETUP_TAG"]

SETUP_TAG = "setup"
#: Largest harvest file the grader reads (a result is at most 10,000 numbers per call).
_MAX_RESULT_BYTES = 16 * 1024 * 1024
NO_RESULTS = ("the grader got no results for this test: your notebook stopped before it ran (a cell "
              "that never ends, a crash, a killed kernel, or too much memory), or it removed what the "
              "grader needed")


class PlanError(RuntimeError):
    """The instructor's notebook cannot be planned (a locked cell or a test cell failed)."""


def _nbgrader(cell) -> dict:
    return (cell.get("metadata") or {}).get("nbgrader") or {}


def is_test_cell(cell) -> bool:
    """An autograded test cell: a graded code cell that is not a solution."""
    m = _nbgrader(cell)
    return cell.get("cell_type") == "code" and bool(m.get("grade")) and not m.get("solution")


@dataclass
class Plan:
    """What the grader checks in one notebook, and what each of its cells is.

    ``cells`` maps each test cell's grade id to its checks, ``points`` to its points;
    ``hidden_cells``: the test cells whose checks use hidden configurations. ``course``: the
    code of every locked, non-solution cell of the instructor's notebook (setup, tests,
    imports) by grade id, as :func:`normalised` code; ``course_names``: the names its test
    cells bind (reference objects, the grading module), which no student code may use.
    ``sections``: the heading each cell stands under (e.g. ``"Problem 1"``), by grade id;
    ``defines``: the grade id of the solution cell that defines each function.
    """

    cells: dict[str, list[Planned]] = field(default_factory=dict)
    points: dict[str, float] = field(default_factory=dict)
    hidden_cells: set[str] = field(default_factory=set)
    course: dict[str, str] = field(default_factory=dict)
    course_names: frozenset[str] = frozenset()
    sections: dict[str, str] = field(default_factory=dict)
    defines: dict[str, str] = field(default_factory=dict)

    def harvest_spec(self) -> dict:
        """What the sandboxed kernel is asked at its end: which functions, which arguments
        (hidden configurations included), the limits, and the course's names to hide."""
        def spec(p: Planned) -> dict:
            out = {"function": p.function, "args": [[a.tolist() for a in c.args] for c in p.cases],
                   "timeout": p.timeout, "budget": p.budget, "watch": list(p.rules.modules)}
            if getattr(p.problem, "frame_var", None):
                out["frame_var"] = p.problem.frame_var  # the frame the student states (Problem 2)
            return out

        return {"hide": sorted(self.course_names),
                "cells": {gid: [spec(p) for p in checks] for gid, checks in self.cells.items()}}


def _source(cell) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else str(src)


_HEADING = re.compile(r"^#{1,3}\s+(.+?)\s*$", re.M)


def _section(markdown: str) -> str | None:
    """The short name of a markdown heading: "## Problem 1 — FK by POE" -> "Problem 1"."""
    m = _HEADING.search(markdown)
    if not m:
        return None
    return re.split(r"\s+[—–:-]\s+|\s*\(", m.group(1), maxsplit=1)[0].strip() or None


def plan_notebook(nb, secret: bytes) -> Plan:
    """Plan the checks of an instructor notebook (``nbformat`` node or dict) with ``secret``.

    Runs, in a fresh namespace of this process, the locked non-solution code cells (except the
    setup cell, tagged ``setup``) and every test cell, with the checks recording instead of
    running; hidden configurations are drawn from ``secret`` (one submission's, see
    :func:`labkit.grading.configs.submission_secret`). Raises :class:`PlanError` naming the
    cell when one fails.
    """
    ns: dict = {"__name__": "__main__"}
    plan = Plan()
    course_names: set[str] = set()
    shared: set[str] = set()  # bound by the course's other cells (imports, configurations): the student's too
    section = None
    tokens = (_configs.planning_secret.set(secret), _configs.planned_keys.set([]))
    try:
        for cell in nb["cells"]:
            meta = _nbgrader(cell)
            gid = meta.get("grade_id", "?")
            if cell.get("cell_type") == "markdown":
                section = _section(_source(cell)) or section
                continue
            if cell.get("cell_type") != "code":
                continue
            if section and "grade_id" in meta:
                plan.sections[gid] = section
            tags = (cell.get("metadata") or {}).get("tags") or []
            if meta.get("locked") and not meta.get("solution") and "grade_id" in meta:
                plan.course[gid] = normalised(_source(cell))
            if meta.get("solution") and "grade_id" in meta:
                for name in _defined(_source(cell)):
                    plan.defines.setdefault(name, gid)
            if is_test_cell(cell):
                recorded: list[Planned] = []
                keys = _configs.planned_keys.get()
                drawn = len(keys)
                token = planning.set(recorded)
                try:
                    _run(cell, ns, gid)
                finally:
                    planning.reset(token)
                if not recorded:
                    raise PlanError(f"test cell {gid!r} runs no labkit.grading check, so the grader "
                                    "cannot decide its points")
                plan.cells[gid] = recorded
                plan.points[gid] = float(meta.get("points", 0))
                if len(keys) > drawn:
                    plan.hidden_cells.add(gid)
                course_names |= _bound(_source(cell))
            elif meta.get("locked") and not meta.get("solution") and SETUP_TAG not in tags:
                _run(cell, ns, gid)
                shared |= _bound(_source(cell))
    finally:
        _configs.planning_secret.reset(tokens[0])
        _configs.planned_keys.reset(tokens[1])
    plan.course_names = frozenset(course_names - shared)
    return plan


def _run(cell, ns: dict, gid: str) -> None:
    try:
        exec(compile(python_source(_source(cell)), f"<cell {gid}>", "exec"), ns)  # noqa: S102 - instructor code
    except Exception as exc:
        raise PlanError(f"cell {gid!r} of the instructor's notebook failed while planning the grading: "
                        f"{type(exc).__name__}: {exc}") from exc


def _tree(source: str) -> ast.Module | None:
    try:
        return ast.parse(python_source(source))
    except (SyntaxError, ValueError, RecursionError):
        return None


def _bound(source: str) -> set[str]:
    """Top-level names a cell binds (assignments, imports, definitions)."""
    tree = _tree(source)
    names: set[str] = set()
    for stmt in tree.body if tree else []:
        for n in ast.walk(stmt):
            if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store):
                names.add(n.id)
            elif isinstance(n, (ast.Import, ast.ImportFrom)):
                names |= {(a.asname or a.name).split(".")[0] for a in n.names}
        if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(stmt.name)
    return names


def _defined(source: str) -> list[str]:
    """Functions a cell defines at its top level."""
    tree = _tree(source)
    return [stmt.name for stmt in (tree.body if tree else [])
            if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef))]


@functools.lru_cache(maxsize=4)
def _plan_cached(path: str, mtime: float, secret: bytes) -> Plan:
    with open(path, encoding="utf-8") as fh:
        return plan_notebook(json.load(fh), secret)


def plan_file(path, secret: bytes) -> Plan:
    """:func:`plan_notebook` of the notebook file ``path``, cached while the file is unchanged."""
    path = os.path.realpath(path)
    return _plan_cached(path, os.stat(path).st_mtime, secret)


def read_results(path) -> dict | None:
    """A harvest file as JSON, or None: no symlinks, FIFOs or oversized files are followed."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_size > _MAX_RESULT_BYTES:
            return None
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(_MAX_RESULT_BYTES + 1)
        out = json.loads(data)
        return out if isinstance(out, dict) else None
    except (OSError, ValueError, RecursionError):
        return None
    finally:
        os.close(fd)


def _calls_for(entry, planned: Planned) -> tuple[list[Call] | None, str]:
    """The harvested calls of one check, validated; or None and why not."""
    n = len(planned.cases)
    if not isinstance(entry, dict) or entry.get("function") != planned.function:
        return None, NO_RESULTS
    if entry.get("missing"):
        return None, (f"{planned.function} is not defined when this test runs. Write it in the solution "
                      f"cell, keep its name exactly, and run the notebook top to bottom.")
    try:
        calls = [Call.from_json(c) for c in entry.get("calls", [])]
    except (ValueError, TypeError, KeyError):
        return None, "the results of your function could not be read by the grader"
    if len(calls) != n:
        return None, NO_RESULTS
    return calls, ""


def _kernel_passed(cell) -> bool | None:
    """Whether the notebook's own run of a test cell passed; None when it did not run (a
    check always prints or raises, so a cell without outputs never finished)."""
    if not cell.get("outputs"):
        return None
    for out in cell.get("outputs", []):
        if out.get("output_type") == "error" or (out.get("output_type") == "stream"
                                                  and out.get("name") == "stderr"):
            return False
    return True


def _kernel_text(cell, limit: int = 1500) -> str:
    parts = []
    for out in cell.get("outputs", []):
        if out.get("output_type") == "stream":
            parts.append(out.get("text", ""))
        elif out.get("output_type") == "error":
            parts.append(f"{out.get('ename')}: {out.get('evalue')}")
    text = "".join(parts)
    return text if len(text) <= limit else text[:limit] + " ..."


def normalised(source: str) -> str:
    """A cell's code without comments and layout (its AST), or the text if it does not parse."""
    tree = _tree(source)
    return ast.dump(tree) if tree is not None else source


def cell_roles(nb, plan: Plan) -> tuple[set[int], dict[str, int]]:
    """Which cells of a submission are the course's, decided by the instructor's notebook.

    A cell is the course's when it carries the grade id of a locked cell of the source and
    holds that cell's code (nbgrader restores locked cells before grading), the first one
    only; or when it is a verbatim copy of a test cell (a student running a test again).
    Tags, ``labkit`` metadata or a claimed grade id alone decide nothing. Returns the indices
    of the course's cells and, by grade id, the index of each test cell.
    """
    course: set[int] = set()
    tests: dict[str, int] = {}
    claimed: set[str] = set()
    test_code = {plan.course[g] for g in plan.cells if g in plan.course}
    for i, cell in enumerate(nb["cells"]):
        if cell.get("cell_type") != "code":
            continue
        gid = _nbgrader(cell).get("grade_id")
        code = normalised(_source(cell))
        if isinstance(gid, str) and gid in plan.course and gid not in claimed and code == plan.course[gid]:
            claimed.add(gid)
            course.add(i)
            if gid in plan.cells:
                tests[gid] = i
        elif code in test_code:
            course.add(i)
    return course, tests


def judge_notebook(nb, plan: Plan, results_dir: str) -> dict:
    """Judge every test cell of the executed ``nb`` from the harvest in ``results_dir``.

    Rewrites each test cell's outputs to the trusted verdict (a printed success line, or an
    ``AssertionError`` output with the feedback) and returns the report:
    ``{"cells": {grade_id: {"points", "max_points", "passed", "notebook_passed" (None: the cell
    never finished), "agree", "notebook_output"}}, "score", "max_score", "flags": [grade ids
    where they disagree]}``. Every code cell that is not the course's (:func:`cell_roles`) is
    the student's code, read by the rules.
    """
    cells = nb["cells"]
    course, tests = cell_roles(nb, plan)
    student = [(i, _source(c)) for i, c in enumerate(cells) if c.get("cell_type") == "code" and i not in course]
    student_code = [src for _, src in student]
    broken = [dataclasses.replace(e, index=student[e.index][0]) for e in syntax_errors(student_code)]
    report: dict = {"cells": {}, "score": 0.0, "max_score": 0.0, "flags": []}
    graded = {p.function for checks in plan.cells.values() for p in checks}
    for gid, checks in plan.cells.items():
        index = tests.get(gid)
        cell = cells[index] if index is not None else None
        hidden = gid in plan.hidden_cells
        data = read_results(os.path.join(results_dir, f"{gid}.json"))
        entries = data.get("checks") if isinstance(data, dict) and data.get("grade_id") == gid else None
        verdicts: list[Verdict] = []
        for k, planned in enumerate(checks):
            entry = entries[k] if isinstance(entries, list) and k < len(entries) else None
            calls, why = _calls_for(entry, planned)
            if calls is None:
                if entry is not None and isinstance(entry, dict) and entry.get("missing"):
                    why = _missing(planned.function, broken, cells, plan) or why
                verdicts.append(Verdict(False, why))
                continue
            problem = _bound_problem(planned, entry)
            cases = planned.cases
            calls = [_quiet(c, hidden) for c in calls]
            if hidden:
                cases = [dataclasses.replace(c, text=f"hidden configuration {n + 1}") for n, c in enumerate(cases)]
            found = violations(student_code, planned.function, planned.rules, graded, plan.course_names)
            verdicts.append(decide(problem, planned.function, cases, calls, found,
                                   planned.rules, planned.timeout, planned.budget))
        passed = all(v.ok for v in verdicts)
        # A notebook cannot judge hidden configurations itself (its kernel holds no answer key
        # and never sees the grader's draw): its own run of a hidden test is no verdict.
        kernel_passed = _kernel_passed(cell) if cell is not None and not hidden else None
        points = plan.points.get(gid, 0.0)
        entry = {"points": points if passed else 0.0, "max_points": points, "passed": passed,
                 "notebook_passed": kernel_passed, "agree": kernel_passed is None or passed == kernel_passed,
                 "notebook_output": _kernel_text(cell) if cell is not None else ""}
        report["cells"][gid] = entry
        report["score"] += entry["points"]
        report["max_score"] += points
        if not entry["agree"]:
            report["flags"].append(gid)
        # nbgrader scores a test cell by its outputs: every cell that claims this grade id
        # shows the trusted verdict, whatever it holds.
        for c in cells:
            if c is cell or (c.get("cell_type") == "code" and _nbgrader(c).get("grade_id") == gid):
                c["outputs"] = _outputs(verdicts, kernel_passed)
    if broken:
        report["syntax_errors"] = [{"cell": e.index + 1, "line": e.line, "message": e.message} for e in broken]
    return report


def _bound_problem(planned: Planned, entry: dict):
    """The problem to judge by: for a frame the student names (``frame_var``), the problem on
    the frame the harvest read from the kernel; where that is no valid frame, the unbound
    problem, whose verdict says why (after "not written yet" and the like)."""
    var = getattr(planned.problem, "frame_var", None)
    if not var:
        return planned.problem
    frame = entry.get("frame")
    if isinstance(frame, str):
        try:
            return planned.problem.with_frame(frame)
        except ValueError as exc:
            why = str(exc)
    elif isinstance(entry.get("frame_type"), str):
        why = (f"{planned.function} was not judged: {var} is a {entry['frame_type'][:40]}, not the name of a "
               f"frame. Set it to a str, e.g. {var} = \"attachment_site\".")
    else:
        why = (f"{planned.function} was not judged: {var} is not set when your notebook ends. Set it to the "
               f"name of the frame your function returns the pose of, e.g. {var} = \"attachment_site\", in "
               "the solution cell, and run the notebook top to bottom.")
    unbound = copy.copy(planned.problem)
    unbound.unbound_note = why
    return unbound


def _missing(function: str, broken: list[SyntaxProblem], cells, plan: Plan) -> str:
    """Why ``function`` is undefined when a cell that should define it does not parse ('' if none)."""
    home = plan.defines.get(function)
    for e in broken:
        cell = cells[e.index]
        gid = _nbgrader(cell).get("grade_id")
        if (home is not None and gid == home) or re.search(rf"\bdef\s+{re.escape(function)}\b", _source(cell)):
            where = plan.sections.get(gid) if isinstance(gid, str) else None
            what = f"your {where} cell" if where else f"cell {e.index + 1}"
            line = f", line {e.line}" if e.line else ""
            return (f"{function} is not defined: syntax error in {what}{line} ({e.message}), so none of "
                    f"that cell ran. Fix it, then run the notebook top to bottom.")
    return ""


#: Exception names shown back from a hidden test (a class of the student's could carry data).
_BUILTIN_ERRORS = frozenset(n for n, v in vars(builtins).items()
                            if isinstance(v, type) and issubclass(v, BaseException)) | {"LinAlgError"}
_PLAIN_TYPES = frozenset({"ndarray", "list", "tuple", "float", "int", "bool", "NoneType", "str", "dict",
                          "set", "bytes", "complex", "matrix", "float64", "float32", "int64", "Matrix"})
_WHERE = re.compile(r"^line \d+")


def _quiet(call: Call, hidden: bool) -> Call:
    """What of a call the feedback may use: never what the submission printed or warned while
    the grader called it; for a hidden test not its messages, names or values either, which
    could carry the configuration back to the student."""
    call = dataclasses.replace(call, stdout="", warnings=[])
    if not hidden:
        return call
    where = [m.group(0) for m in (_WHERE.match(w) for w in call.exc_where) if m]
    return dataclasses.replace(
        call, returned=_quiet_returned(call.returned) if call.returned is not None else None,
        exc_type=call.exc_type if call.exc_type in _BUILTIN_ERRORS else ("Exception" if call.exc_type else ""),
        exc_message="", exc_where=where)


def _quiet_returned(r: Returned) -> Returned:
    return dataclasses.replace(r, type_name=r.type_name if r.type_name in _PLAIN_TYPES else "object",
                               detail="", items=[_quiet_returned(it) for it in r.items])


def _outputs(verdicts: list[Verdict], kernel_passed: bool | None) -> list[dict]:
    ok_lines = [v.message for v in verdicts if v.ok]
    failed = [v.message for v in verdicts if not v.ok]
    outs = []
    if ok_lines:
        outs.append({"output_type": "stream", "name": "stdout", "text": "\n".join(ok_lines) + "\n"})
    if failed:
        msg = "\n\n".join(failed)
        if kernel_passed is True:
            msg = ("(Your notebook's own run of this test passed, but the grader, calling your functions "
                   "itself, found otherwise.)\n" + msg)
        outs.append({"output_type": "error", "ename": "AssertionError", "evalue": msg,
                     "traceback": ["\x1b[0;31mAssertionError\x1b[0m: " + msg]})
    return [nbformat.from_dict(o) for o in outs]
