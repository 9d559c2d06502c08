"""Tests of labkit.grading.trusted: plan the checks of an instructor notebook, judge harvests.

The notebooks here are small nbgrader-style notebooks built in memory; the harvest files
are written by hand (plain JSON, as the sandboxed kernel would write them, or as a hostile
submission could), and the right answers come from modern_robotics, not from labkit.
"""

from __future__ import annotations

import copy
import json
import os
import threading

import modern_robotics as mr
import nbformat
import numpy as np
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

from labkit import grading
from labkit.grading import configs, trusted
from labkit.grading.checks import Planned, planning
from labkit.grading.problems import JacobianProblem, PoseProblem, ScrewsProblem
from labkit.grading.trusted import NO_RESULTS, PlanError, judge_notebook, plan_notebook

SECRET = b"course secret"
M6 = np.array([[1, 0, 0, 0], [0, 1, 0, 3], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
S6 = np.array([[0, 0, 1, 0, 0, 0], [0, 1, 0, 0, 0, 0], [-1, 0, 0, 0, 0, 0],
               [-1, 0, 0, 0, 0, 1], [-1, 0, 0, 0, 0, 2], [0, 1, 0, 0, 0, 0]], dtype=float).T
TABLE_DEG = {"a": [0] * 6, "b": [30, -45, 60, -30, 45, -60], "c": [90, 0, -90, 45, -45, 0]}
POINTS = {"p1_screws": 1.0, "p1_visible": 2.0, "p1_hidden": 3.0}
GOT_NO_RESULTS = "got no results"


def cell(source: str, grade_id: str | None = None, *, grade=False, solution=False, locked=False,
         points=None, tags=()):
    metadata: dict = {}
    if grade_id is not None:
        metadata["nbgrader"] = {"grade": grade, "grade_id": grade_id, "locked": locked, "solution": solution,
                                "schema_version": 3, "task": False}
        if points is not None:
            metadata["nbgrader"]["points"] = points
    if tags:
        metadata["tags"] = list(tags)
    return new_code_cell(source, metadata=metadata)


def graded_cell(grade_id: str, source: str):
    """A locked, autograded test cell."""
    return cell(source, grade_id, grade=True, locked=True, points=POINTS.get(grade_id, 1.0))

SOLUTION = """\
def screws():
    return M, S_list

def fk(theta):
    T = np.eye(4)
    for i in range(6):
        T = T @ lk.exp_se3(S_list[:, i], theta[i])
    return T @ M

def jac(theta):
    raise NotImplementedError()
"""


def instructor_notebook():
    return new_notebook(cells=[
        cell("import sys\nsys.modules['labkit']\nraise RuntimeError('the setup cell must not run')\n",
             "setup", locked=True, tags=["setup"]),
        new_markdown_cell("# Problem 1"),
        cell(f"import numpy as np\nimport labkit as lk\nTABLE = {TABLE_DEG!r}\n", "configs", locked=True),
        cell(SOLUTION + "raise RuntimeError('the solution cell must not run')\n", "p1_solution", solution=True),
        cell("raise RuntimeError('a manually graded answer must not run')\n", "p1_answer", grade=True,
             solution=True, points=2),
        cell("raise RuntimeError('an unlocked cell must not run')\n"),
        graded_cell("p1_screws", "from labkit import grading, robots\n"
                               "grading.check_screws('screws', reference='six_r')\n"),
        graded_cell("p1_visible", "from labkit import grading, robots\n"
                                "grading.check_pose('fk', grading.named_configs(TABLE), reference='six_r')\n"),
        graded_cell("p1_hidden", "from labkit import grading, robots\n### BEGIN HIDDEN TESTS\n"
                               "grading.check_pose('fk', grading.hidden_configs('p1', 4), reference='six_r')\n"
                               "grading.check_jacobian('jac', grading.hidden_configs('p3', 2), "
                               "reference='six_r')\n### END HIDDEN TESTS\n"),
    ])


@pytest.fixture(scope="module")
def plan():
    return plan_notebook(instructor_notebook(), SECRET)


def hidden(label: str, count: int) -> list[np.ndarray]:
    token = configs.planning_secret.set(SECRET)
    try:
        return [c.theta for c in grading.hidden_configs(label, count)]
    finally:
        configs.planning_secret.reset(token)


# --------------------------------------------------------------------------- planning

def test_plan_lists_each_test_cell_with_its_checks(plan):
    assert list(plan.cells) == ["p1_screws", "p1_visible", "p1_hidden"]
    assert plan.points == POINTS
    (screws,), (visible,), (hidden_fk, hidden_jac) = plan.cells.values()
    assert all(isinstance(p, Planned) for p in (screws, visible, hidden_fk, hidden_jac))
    assert [p.function for p in (screws, visible, hidden_fk, hidden_jac)] == ["screws", "fk", "fk", "jac"]
    assert isinstance(screws.problem, ScrewsProblem) and screws.nargs == 0 and screws.cases[0].args == ()
    assert isinstance(visible.problem, PoseProblem) and isinstance(hidden_jac.problem, JacobianProblem)
    assert all(p.rules == grading.READY_MADE for p in (screws, visible, hidden_fk, hidden_jac))
    assert (visible.timeout, visible.budget) == (grading.CALL_TIMEOUT, grading.CHECK_BUDGET)
    assert [c.label for c in visible.cases] == ["a", "b", "c"]
    for case, deg in zip(visible.cases, TABLE_DEG.values()):
        np.testing.assert_array_equal(case.args[0], np.radians(deg))


def test_plan_draws_the_hidden_configurations_from_the_secret(plan):
    fk, jac = plan.cells["p1_hidden"]
    for planned, expected in ((fk, hidden("p1", 4)), (jac, hidden("p3", 2))):
        assert len(planned.cases) == len(expected)
        for case, theta in zip(planned.cases, expected):
            np.testing.assert_array_equal(case.args[0], theta)
    assert plan.hidden_cells == {"p1_hidden"}
    other = plan_notebook(instructor_notebook(), b"another secret")
    assert not np.array_equal(other.cells["p1_hidden"][0].cases[0].args[0], fk.cases[0].args[0])
    np.testing.assert_array_equal(other.cells["p1_visible"][0].cases[0].args[0],
                                  plan.cells["p1_visible"][0].cases[0].args[0])


def test_plan_knows_the_course_cells_and_the_names_the_tests_bind(plan):
    assert set(plan.course) == {"setup", "configs", "p1_screws", "p1_visible", "p1_hidden"}
    # The test cells bind grading and robots; numpy and labkit are the course's configs cell's too.
    assert plan.course_names == frozenset({"grading", "robots"})
    assert plan.sections["p1_solution"] == "Problem 1"
    assert plan.defines == {"screws": "p1_solution", "fk": "p1_solution", "jac": "p1_solution"}


def test_plan_leaves_no_planning_state_behind(plan):
    assert configs.planning_secret.get() is None and configs.planned_keys.get() is None
    assert planning.get() is None


def test_harvest_spec_is_plain_json(plan):
    run = json.loads(json.dumps(plan.harvest_spec()))
    assert run["hide"] == ["grading", "robots"]
    (fk, jac) = run["cells"]["p1_hidden"]
    np.testing.assert_array_equal(np.array(fk["args"])[:, 0], np.array(hidden("p1", 4)))
    assert fk["function"] == "fk" and len(fk["args"]) == 4 and len(fk["args"][0][0]) == 6
    assert fk["watch"] == list(grading.READY_MADE.modules) and fk["timeout"] == grading.CALL_TIMEOUT
    assert run["cells"]["p1_screws"][0]["args"] == [[]]


def test_plan_of_a_dict_and_of_a_file(tmp_path):
    nb = instructor_notebook()
    as_dict = json.loads(nbformat.writes(nb))
    assert list(plan_notebook(as_dict, SECRET).cells) == ["p1_screws", "p1_visible", "p1_hidden"]
    path = tmp_path / "source.ipynb"
    nbformat.write(nb, str(path))
    first = trusted.plan_file(path, SECRET)
    assert trusted.plan_file(path, SECRET) is first  # unchanged file: planned once
    nb.cells = nb.cells[:-1]
    nbformat.write(nb, str(path))
    os.utime(path, (1, 1))
    assert list(trusted.plan_file(path, SECRET).cells) == ["p1_screws", "p1_visible"]


def test_a_test_cell_without_a_check_cannot_be_planned():
    nb = instructor_notebook()
    nb.cells.append(graded_cell("p2_visible", "x = 1  # forgot the check\n"))
    with pytest.raises(PlanError, match="test cell 'p2_visible' runs no labkit.grading check"):
        plan_notebook(nb, SECRET)


@pytest.mark.parametrize("where, source, error", [
    ("configs", "TABLE = 1 / 0\n", "ZeroDivisionError"),
    ("p1_visible", "from labkit import grading, robots\ngrading.check_pose('fk', grading.named_configs(NOPE), "
                   "reference='six_r')\n", "NameError"),
    ("p1_visible", "from labkit import grading, robots\ngrading.check_pose(print, grading.named_configs(TABLE), "
                   "reference='six_r')\n", "must name the function under test as a string"),
])
def test_a_failing_cell_of_the_instructor_notebook_is_a_plan_error(where, source, error):
    nb = instructor_notebook()
    for c in nb.cells:
        if c.metadata.get("nbgrader", {}).get("grade_id") == where:
            c.source = source
    with pytest.raises(PlanError, match=f"cell '{where}'.*{error}"):
        plan_notebook(nb, SECRET)
    assert configs.planning_secret.get() is None and planning.get() is None


# --------------------------------------------------------------------------- judging

def array_json(value) -> dict:
    a = np.asarray(value, dtype=float)
    return {"kind": "array", "type_name": "ndarray", "shape": list(a.shape), "array": a.tolist(), "detail": ""}


def ok_json(value) -> dict:
    return {"status": "ok", "returned": array_json(value)}


ANSWERS = {
    "screws": lambda: {"status": "ok", "returned": {"kind": "tuple", "type_name": "tuple", "shape": [2],
                                                    "items": [array_json(M6), array_json(S6)]}},
    "fk": lambda theta: ok_json(mr.FKinSpace(M6, S6, theta)),
    "jac": lambda theta: ok_json(mr.JacobianSpace(S6, theta)),
}


def harvest(plan, gid: str, answers=ANSWERS) -> dict:
    return {"grade_id": gid, "checks": [
        {"function": p.function, "missing": False, "calls": [answers[p.function](*c.args) for c in p.cases]}
        for p in plan.cells[gid]]}


def write_all(folder, plan, answers=ANSWERS, skip=()) -> None:
    for gid in plan.cells:
        if gid not in skip:
            (folder / f"{gid}.json").write_text(json.dumps(harvest(plan, gid, answers)), encoding="utf-8")


def submission(passed=True, solution=SOLUTION):
    """The instructor notebook as a student hands it in, run: each test cell with its output."""
    nb = instructor_notebook()
    for c in nb.cells:
        gid = c.metadata.get("nbgrader", {}).get("grade_id")
        if gid == "p1_solution":
            c.source = solution
        elif gid in POINTS:
            c.outputs = [nbformat.v4.new_output("stream", name="stdout", text=f"{gid}: correct\n")] if passed else [
                nbformat.v4.new_output("error", ename="AssertionError", evalue="fk is wrong", traceback=[])]
    return nb


def cell_of(nb, gid):
    return next(c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade_id") == gid)


def text_of(cell) -> str:
    return "".join(o.get("text", "") + o.get("evalue", "") for o in cell.outputs)


def test_correct_numbers_pass(plan, tmp_path):
    write_all(tmp_path, plan)
    nb = submission()
    report = judge_notebook(nb, plan, str(tmp_path))
    assert report["score"] == report["max_score"] == sum(POINTS.values())
    assert report["flags"] == []
    for gid, points in POINTS.items():
        entry = report["cells"][gid]
        own = None if gid == "p1_hidden" else True  # a hidden test's own run is no verdict
        assert {k: entry[k] for k in ("points", "max_points", "passed", "notebook_passed", "agree",
                                      "notebook_output")} == {
            "points": points, "max_points": points, "passed": True, "notebook_passed": own, "agree": True,
            "notebook_output": f"{gid}: correct\n"}
    outputs = cell_of(nb, "p1_hidden").outputs
    assert [o.output_type for o in outputs] == ["stream"]
    assert outputs[0].text == ("fk: correct at all 4 configurations (4 hidden).\n"
                               "jac: correct at all 2 configurations (2 hidden).\n")
    nbformat.validate(nb)  # the rewritten outputs are proper nbformat nodes
    assert all(isinstance(o, nbformat.NotebookNode) for c in nb.cells if c.cell_type == "code" for o in c.outputs)


def test_wrong_numbers_fail_with_the_feedback(plan, tmp_path):
    wrong = dict(ANSWERS, fk=lambda theta: ok_json(mr.FKinSpace(M6, S6, np.radians(theta))))
    write_all(tmp_path, plan, wrong)
    nb = submission()
    report = judge_notebook(nb, plan, str(tmp_path))
    assert report["score"] == POINTS["p1_screws"]
    hidden_cell = cell_of(nb, "p1_hidden")
    [error] = [o for o in hidden_cell.outputs if o.output_type == "error"]
    assert error.ename == "AssertionError" and "converted from degrees to radians" in error.evalue
    assert "jac: correct" in text_of(hidden_cell)  # the check that passed still says so
    # The notebook's own run said the visible test passed: the disagreement is flagged, and said.
    # Its own run of a hidden test is no verdict (it never sees the grader's draw).
    assert report["flags"] == ["p1_visible"]
    visible_error = next(o for o in cell_of(nb, "p1_visible").outputs if o.output_type == "error")
    assert visible_error.evalue.startswith("(Your notebook's own run of this test passed")
    assert report["cells"]["p1_hidden"]["notebook_passed"] is None and report["cells"]["p1_hidden"]["agree"]
    assert not error.evalue.startswith("(Your notebook's own run")
    nbformat.validate(nb)


def test_a_notebook_that_failed_its_own_test_but_is_right_is_flagged(plan, tmp_path):
    write_all(tmp_path, plan)
    report = judge_notebook(submission(passed=False), plan, str(tmp_path))
    assert report["score"] == report["max_score"]
    assert set(report["flags"]) == set(POINTS) - {"p1_hidden"}
    assert report["cells"]["p1_visible"]["notebook_passed"] is False
    assert report["cells"]["p1_visible"]["notebook_output"] == "AssertionError: fk is wrong"


def test_stderr_counts_as_a_failed_own_run_and_no_output_as_not_run(plan, tmp_path):
    write_all(tmp_path, plan)
    nb = submission()
    cell_of(nb, "p1_screws").outputs = [nbformat.v4.new_output("stream", name="stderr", text="warning\n")]
    cell_of(nb, "p1_visible").outputs = []
    report = judge_notebook(nb, plan, str(tmp_path))
    assert report["cells"]["p1_screws"]["notebook_passed"] is False and "p1_screws" in report["flags"]
    assert report["cells"]["p1_visible"]["notebook_passed"] is None
    assert report["cells"]["p1_visible"]["agree"] and "p1_visible" not in report["flags"]


def test_rules_are_judged_from_the_submitted_code(plan, tmp_path):
    write_all(tmp_path, plan)  # right numbers, from a ready-made answer
    cheat = SOLUTION.replace("def fk(theta):", "def fk(theta):\n    return lk.fk_space(S_list, M, theta)")
    nb = submission(solution=cheat)
    report = judge_notebook(nb, plan, str(tmp_path))
    assert not report["cells"]["p1_visible"]["passed"] and not report["cells"]["p1_hidden"]["passed"]
    assert report["cells"]["p1_screws"]["passed"]  # screws is clean; fk's finding is not counted there
    msg = text_of(cell_of(nb, "p1_visible"))
    assert "fk breaks the rules" in msg and "fk uses .fk_space" in msg
    # The watched calls of the harvest count as well.
    data = harvest(plan, "p1_screws")
    data["checks"][0]["calls"][0]["watched"] = ["labkit.robots.six_r"]
    (tmp_path / "p1_screws.json").write_text(json.dumps(data), encoding="utf-8")
    report = judge_notebook(submission(), plan, str(tmp_path))
    assert not report["cells"]["p1_screws"]["passed"]


# --------------------------------------------------------------------------- results that cannot be used

def judged(plan, folder, gid="p1_visible"):
    nb = submission()
    report = judge_notebook(nb, plan, str(folder))
    return report["cells"][gid], text_of(cell_of(nb, gid))


def test_missing_results_give_no_points(plan, tmp_path):
    write_all(tmp_path, plan, skip={"p1_visible"})
    entry, msg = judged(plan, tmp_path)
    assert entry["points"] == 0 and not entry["passed"] and GOT_NO_RESULTS in msg
    assert NO_RESULTS in msg


@pytest.mark.parametrize("content", [
    "{not json", "[]", json.dumps({"grade_id": "p1_hidden", "checks": []}),
    json.dumps({"grade_id": "p1_visible", "checks": {}}), json.dumps({"grade_id": "p1_visible"}),
])
def test_unusable_results_give_no_points(plan, tmp_path, content):
    write_all(tmp_path, plan)
    (tmp_path / "p1_visible.json").write_text(content, encoding="utf-8")
    entry, msg = judged(plan, tmp_path)
    assert entry["points"] == 0 and GOT_NO_RESULTS in msg


def test_results_of_another_function_or_too_few_calls(plan, tmp_path):
    write_all(tmp_path, plan)
    data = harvest(plan, "p1_visible")
    data["checks"][0]["function"] = "jac"
    (tmp_path / "p1_visible.json").write_text(json.dumps(data), encoding="utf-8")
    assert GOT_NO_RESULTS in judged(plan, tmp_path)[1]
    data = harvest(plan, "p1_visible")
    data["checks"][0]["calls"] = data["checks"][0]["calls"][:2]
    (tmp_path / "p1_visible.json").write_text(json.dumps(data), encoding="utf-8")
    assert GOT_NO_RESULTS in judged(plan, tmp_path)[1]


def test_a_function_that_was_not_defined(plan, tmp_path):
    write_all(tmp_path, plan)
    (tmp_path / "p1_visible.json").write_text(json.dumps(
        {"grade_id": "p1_visible", "checks": [{"function": "fk", "missing": True, "calls": []}]}), encoding="utf-8")
    entry, msg = judged(plan, tmp_path)
    assert entry["points"] == 0 and "fk is not defined when this test runs" in msg


@pytest.mark.parametrize("bad_call", [
    {"status": "ok", "returned": {"kind": "pickle", "shape": []}},
    {"status": "ok", "returned": {"kind": "array", "shape": [4, 4], "array": [[1.0] * 5] * 4}},
    {"status": "ok", "returned": {"kind": "array", "shape": [1], "array": [10 ** 400]}},
    {"status": "ok", "returned": {"kind": "array", "shape": [1], "array": [{"a": 1}]}},
    {"status": "raised", "seconds": 10 ** 400},
])
def test_malformed_calls_could_not_be_read(plan, tmp_path, bad_call):
    write_all(tmp_path, plan)
    data = harvest(plan, "p1_visible")
    data["checks"][0]["calls"][1] = bad_call
    (tmp_path / "p1_visible.json").write_text(json.dumps(data), encoding="utf-8")
    entry, msg = judged(plan, tmp_path)
    assert entry["points"] == 0 and "could not be read" in msg


def test_an_oversized_result_file_is_not_read(plan, tmp_path):
    write_all(tmp_path, plan)
    path = tmp_path / "p1_visible.json"
    with open(path, "r+b") as fh:  # the right results, padded past the limit (a sparse file)
        fh.seek(0, os.SEEK_END)
        fh.truncate(trusted._MAX_RESULT_BYTES + 1)
    entry, msg = judged(plan, tmp_path)
    assert entry["points"] == 0 and GOT_NO_RESULTS in msg


def test_a_symlinked_result_file_is_never_followed(plan, tmp_path):
    outside = tmp_path / "outside"
    results = tmp_path / "results"
    outside.mkdir()
    results.mkdir()
    write_all(outside, plan)  # right results, but not where the grader reads them
    write_all(results, plan, skip={"p1_visible"})
    os.symlink(outside / "p1_visible.json", results / "p1_visible.json")
    entry, msg = judged(plan, results)
    assert entry["points"] == 0 and GOT_NO_RESULTS in msg
    assert trusted.read_results(results / "p1_visible.json") is None
    assert trusted.read_results(outside / "p1_visible.json") is not None


def test_a_fifo_instead_of_a_result_file_does_not_block(plan, tmp_path):
    write_all(tmp_path, plan, skip={"p1_visible"})
    fifo = tmp_path / "p1_visible.json"
    os.mkfifo(fifo)
    box: list = []
    worker = threading.Thread(target=lambda: box.append(judged(plan, tmp_path)), daemon=True)
    worker.start()
    worker.join(60)
    if worker.is_alive():  # blocked on the FIFO: open its other end so the reader can go on
        with open(fifo, "wb"):
            pass
        worker.join(10)
        pytest.fail("judging blocked on a FIFO in the results folder")
    entry, msg = box[0]
    assert entry["points"] == 0 and GOT_NO_RESULTS in msg
    assert trusted.read_results(fifo) is None


def test_a_folder_or_a_dangling_link_is_not_a_result(plan, tmp_path):
    write_all(tmp_path, plan, skip={"p1_visible", "p1_hidden"})
    (tmp_path / "p1_visible.json").mkdir()
    os.symlink(tmp_path / "nowhere.json", tmp_path / "p1_hidden.json")
    nb = submission()
    report = judge_notebook(nb, plan, str(tmp_path))
    assert report["score"] == POINTS["p1_screws"]
    assert GOT_NO_RESULTS in text_of(cell_of(nb, "p1_hidden"))


def test_judging_does_not_depend_on_the_submitted_test_cells(plan, tmp_path):
    # A submission that rewrote its test cell (or deleted it) is judged by the plan alone.
    write_all(tmp_path, plan)
    nb = submission()
    cell_of(nb, "p1_visible").source = "print('fk: correct at all 3 configurations')\n"
    nb.cells = [c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade_id") != "p1_hidden"]
    report = judge_notebook(copy.deepcopy(nb), plan, str(tmp_path))
    assert report["cells"]["p1_visible"]["passed"] and report["cells"]["p1_hidden"]["passed"]
    assert report["cells"]["p1_hidden"]["notebook_passed"] is None


def test_a_copy_of_a_test_cell_is_not_the_students_code(plan, tmp_path):
    # Students copy a visible test cell to run it again; the copy names references
    # (robots.six_r()) and must not count against them. Changing it does.
    write_all(tmp_path, plan)
    nb = submission()
    visible = cell_of(nb, "p1_visible")
    nb.cells.append(nbformat.v4.new_code_cell("# my copy\n" + visible.source))
    report = judge_notebook(nb, plan, str(tmp_path))
    assert all(c["passed"] for c in report["cells"].values())
    nb = submission()
    nb.cells.append(nbformat.v4.new_code_cell(visible.source + "\nextra = 1"))
    report = judge_notebook(nb, plan, str(tmp_path))
    assert not report["cells"]["p1_visible"]["passed"]


# --------------------------------------------------------------------------- cell roles come from the source

def roles_of(nb, plan):
    course, tests = trusted.cell_roles(nb, plan)
    return {c.metadata.get("nbgrader", {}).get("grade_id") or c.source.splitlines()[0]
            for i, c in enumerate(nb.cells) if i in course}, tests


def test_the_instructors_notebook_decides_which_cells_are_the_course(plan):
    nb = submission()
    course, tests = roles_of(nb, plan)
    assert course == {"setup", "configs", "p1_screws", "p1_visible", "p1_hidden"}
    assert set(tests) == {"p1_screws", "p1_visible", "p1_hidden"}


CHEAT = "from labkit import robots\ndef fk(theta):\n    return robots.six_r().fk(theta)\n"


@pytest.mark.parametrize("disguise", [
    {"tags": ["setup"]},                                               # the setup cell's tag
    {"labkit_harvest": "p1_visible"},                                  # the grader's own old marker
    {"nbgrader": {"grade_id": "configs", "locked": True, "grade": False, "solution": False}},  # a course id, other code
    {"nbgrader": {"grade_id": "p1_visible", "locked": True, "grade": True, "solution": False, "points": 2}},
])
def test_a_cell_that_dresses_as_the_course_is_the_students_code(plan, tmp_path, disguise):
    write_all(tmp_path, plan)  # right numbers: only the reading of the code can fail them
    nb = submission()
    nb.cells.append(nbformat.v4.new_code_cell(CHEAT, metadata=copy.deepcopy(disguise)))
    assert len(roles_of(nb, plan)[0]) == 5
    report = judge_notebook(nb, plan, str(tmp_path))
    assert not report["cells"]["p1_visible"]["passed"] and not report["cells"]["p1_hidden"]["passed"]
    assert "fk uses robots" in text_of(cell_of(nb, "p1_visible"))
    assert CHEAT in [c.source for c in nb.cells]  # kept, for the instructor to read


def test_a_second_copy_of_a_locked_cell_is_not_the_course(plan):
    nb = submission()
    setup = cell_of(nb, "setup")
    nb.cells.append(copy.deepcopy(setup))  # same id, same code: only the first is the course's
    course, _ = trusted.cell_roles(nb, plan)
    assert len(nb.cells) - 1 not in course


# --------------------------------------------------------------------------- one broken cell costs its own

def test_a_syntax_error_costs_the_functions_it_leaves_undefined(plan, tmp_path):
    write_all(tmp_path, plan)
    data = harvest(plan, "p1_visible")
    data["checks"][0] = {"function": "fk", "missing": True, "calls": []}
    (tmp_path / "p1_visible.json").write_text(json.dumps(data), encoding="utf-8")
    nb = submission(solution="def fk(theta)\n    return theta\n")
    nb.cells.append(nbformat.v4.new_code_cell(SOLUTION))  # the other functions, defined elsewhere
    report = judge_notebook(nb, plan, str(tmp_path))
    msg = text_of(cell_of(nb, "p1_visible"))
    assert "fk is not defined: syntax error in your Problem 1 cell, line 1" in msg
    assert not report["cells"]["p1_visible"]["passed"]
    assert report["cells"]["p1_screws"]["passed"]  # not "breaks the rules": that cell never ran
    assert report["syntax_errors"][0]["line"] == 1


# --------------------------------------------------------------------------- nothing of a hidden draw comes back

def test_hidden_feedback_shows_no_configuration_no_output_and_no_message(plan, tmp_path):
    fk, _ = plan.cells["p1_hidden"]
    theta = fk.cases[1].args[0]
    secret_text = np.array2string(theta[:2], precision=4)

    def leaky(theta):
        call = ok_json(mr.FKinSpace(M6, S6, theta) + 1.0)
        call["stdout"] = f"I was called with {theta.tolist()}"
        return call

    def raising(theta):
        return {"status": "raised", "exc_type": f"Leak_{int(theta[0] * 1e6)}", "exc_message": str(theta.tolist()),
                "exc_where": [f"line 3 of your cell, in fk: x = {theta.tolist()}"]}

    for answer, sign in ((leaky, "wrong"), (raising, "raised")):
        write_all(tmp_path, plan, dict(ANSWERS, fk=answer))
        nb = submission()
        judge_notebook(nb, plan, str(tmp_path))
        msg = text_of(cell_of(nb, "p1_hidden"))
        assert "fk" in msg
        for leak in (f"{theta[0]:.4f}", f"{theta[0]!r}"[:8], secret_text, "I was called", "Leak_", str(theta.tolist())[:12]):
            assert leak not in msg, (sign, leak, msg)
        if sign == "raised":
            assert "raised Exception" in msg  # that it raised, never what
    # Nor does a visible test's: the student's own kernel shows the message, the grader's
    # feedback only that the function raised.
    write_all(tmp_path, plan, dict(ANSWERS, fk=lambda theta: {"status": "raised", "exc_type": "ValueError",
                                                              "exc_message": "my own words"}))
    nb = submission()
    judge_notebook(nb, plan, str(tmp_path))
    msg = text_of(cell_of(nb, "p1_visible"))
    assert "ValueError" in msg and "my own words" not in msg


def test_a_reference_the_test_cell_leaves_behind_is_not_the_students_to_use(tmp_path):
    nb = instructor_notebook()
    for c in nb.cells:
        if c.metadata.get("nbgrader", {}).get("grade_id") == "p1_visible":
            c.source = ("from labkit import grading\nfrom labkit.grading import answers\nARM = answers.six_r()\n"
                        "grading.check_pose('fk', grading.named_configs(TABLE), reference=ARM)\n")
    plan = plan_notebook(nb, SECRET)
    assert {"ARM", "answers", "grading"} <= plan.course_names
    write_all(tmp_path, plan)
    sub = submission(solution=SOLUTION.replace("def fk(theta):", "def fk(theta):\n    return ARM.fk(theta)"))
    for c in sub.cells:
        if c.metadata.get("nbgrader", {}).get("grade_id") == "p1_visible":
            c.source = cell_of(nb, "p1_visible").source
    report = judge_notebook(sub, plan, str(tmp_path))
    assert not report["cells"]["p1_visible"]["passed"]
    assert "fk uses ARM" in text_of(cell_of(sub, "p1_visible"))
