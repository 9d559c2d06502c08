"""The practice exercises of the task notebooks (assignment ``lab2``, ungraded).

Every task notebook has at least one core exercise (``# YOUR CODE HERE`` in the
release) followed by a self-check cell (tag ``self-check``), optional exercises that the
default release shows worked (:mod:`labkit.exercises`), and a prediction question. A
release run top to bottom with every exercise blank has no error at all: each self-check
prints "not yet written" and later cells fall back on labkit; with the solutions filled in,
every self-check passes.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import nbformat
import pytest

REPO = Path(__file__).resolve().parents[1]
SOURCE = REPO / "notebooks" / "source" / "lab2"
RELEASE = REPO / "notebooks" / "release" / "lab2"
TASKS = sorted(SOURCE.glob("0*.ipynb"))
IDS = [p.stem for p in TASKS]
SELF_CHECK = "self-check"
STUBS = ("# YOUR CODE HERE", "YOUR ANSWER HERE")


def _nbgrader(cell) -> dict:
    return cell.metadata.get("nbgrader", {})


def _is_stub(cell) -> bool:
    return any(stub in cell.source for stub in STUBS)


@pytest.mark.parametrize("source", TASKS, ids=IDS)
def test_each_exercise_is_followed_by_its_self_check(source):
    cells = nbformat.read(source, as_version=4).cells
    exercises = [k for k, c in enumerate(cells) if c.cell_type == "code" and _nbgrader(c).get("solution")]
    assert exercises, f"{source.name} has no exercise (nbgrader solution cell)"
    for k in exercises:
        assert "### BEGIN SOLUTION" in cells[k].source, f"{source.name}: solution cell {cells[k].id} has no region"
        following = next(c for c in cells[k + 1:] if c.cell_type == "code")
        assert SELF_CHECK in following.metadata.get("tags", []), (
            f"{source.name}: the code cell after exercise {cells[k].id} must be its self-check "
            f"(tag {SELF_CHECK!r})")
    assert not any(_nbgrader(c).get("grade") for c in cells), "lab2 is ungraded: no grade cells"


@pytest.mark.parametrize("source", TASKS, ids=IDS)
def test_release_holds_the_exercises(source):
    cells = nbformat.read(RELEASE / source.name, as_version=4).cells
    stubs = [c for c in cells if c.cell_type == "code" and "raise NotImplementedError()" in c.source]
    assert stubs, f"the release of {source.name} has no exercise left"
    assert all(_nbgrader(c).get("solution") for c in stubs), "only core exercises are blank by default"


def test_the_discussion_question_of_task_3_keeps_its_model_answer_for_instructors():
    def answer(path):
        return next(c for c in nbformat.read(path, as_version=4).cells if c.id == "3d-a").source
    name = "03_so101_mujoco.ipynb"
    assert "Model answer" in answer(SOURCE / name)
    assert answer(RELEASE / name).strip() == "YOUR ANSWER HERE"


def _run(nb, path):
    from nbclient import NotebookClient

    os.environ.setdefault("LABKIT_MODE", "ci")
    NotebookClient(nb, timeout=600, kernel_name="python3", allow_errors=True,
                   resources={"metadata": {"path": str(path)}}).execute()
    return nb


def _errors(nb) -> dict:
    return {c.id: next(o for o in c.outputs if o.output_type == "error") for c in nb.cells
            if c.cell_type == "code" and any(o.output_type == "error" for o in c.outputs)}


def _text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


def _self_checks(nb) -> list:
    return [c for c in nb.cells if c.cell_type == "code" and SELF_CHECK in c.metadata.get("tags", [])]


@pytest.fixture(scope="module")
def all_release(tmp_path_factory) -> Path:
    """The lab2 release with every optional exercise as an exercise, made now in a course copy."""
    from labkit.course import Course
    from labkit.course.commands import release

    root = tmp_path_factory.mktemp("course")
    config = (REPO / "notebooks" / "nbgrader_config.py").read_text(encoding="utf-8")
    (root / "nbgrader_config.py").write_text(config + '\nc.OptionalExercises.release = "all"\n',
                                             encoding="utf-8")
    shutil.copytree(SOURCE, root / "source" / "lab2")
    return release(Course(root), "lab2")


@pytest.mark.slow
@pytest.mark.parametrize("source", TASKS, ids=IDS)
def test_blank_core_release_runs_to_the_end_and_each_self_check_says_not_yet(source):
    nb = _run(nbformat.read(RELEASE / source.name, as_version=4), RELEASE)
    errors = _errors(nb)
    assert not errors, "cells that fail with the exercises blank: " + "; ".join(
        f"{k}: {o.ename}: {o.evalue}" for k, o in errors.items())
    checks = _self_checks(nb)
    assert checks
    for cell in checks:
        assert "not yet written" in _text(cell), f"self-check {cell.id} of a blank exercise says {_text(cell)!r}"


@pytest.mark.slow
@pytest.mark.parametrize("source", TASKS, ids=IDS)
def test_all_release_blank_then_solved(source, all_release):
    """Every optional exercise as an exercise: blank, it runs to the end saying "not yet" in each
    self-check; with the instructor's solutions filled back in, every self-check passes."""
    src = {c.id: c for c in nbformat.read(source, as_version=4).cells}
    blank = nbformat.read(all_release / source.name, as_version=4)
    nb = _run(nbformat.read(all_release / source.name, as_version=4), all_release)
    assert not _errors(nb), f"errors in the blank 'all' release: {_errors(nb)}"
    for cell in _self_checks(nb):
        assert "not yet written" in _text(cell), f"{cell.id}: {_text(cell)!r}"

    solved = nbformat.read(all_release / source.name, as_version=4)
    for cell in solved.cells:
        if cell.cell_type == "code" and "raise NotImplementedError()" in cell.source:
            cell.source = src[cell.id].source
    nb = _run(solved, all_release)
    assert not _errors(nb), f"errors with the solutions filled in: {_errors(nb)}"
    for cell in _self_checks(nb):
        out = _text(cell)
        assert out.strip() and "Not right" not in out and "not yet" not in out, f"{cell.id}: {out!r}"
        assert "correct" in out or "are right" in out, f"{cell.id}: {out!r}"


def test_core_release_shows_the_optional_exercises_worked():
    for source in TASKS:
        cells = nbformat.read(RELEASE / source.name, as_version=4).cells
        assert not [c.id for c in cells if c.metadata.get("labkit", {}).get("show") == "exercise"]
        worked = [c for c in cells if c.metadata.get("labkit", {}).get("optional_exercise")
                  and not c.metadata["labkit"].get("show")]
        assert all("NotImplementedError" not in c.source and "SOLUTION" not in c.source for c in worked)


def test_task_notebooks_do_not_use_the_graded_answer_key():
    for source in TASKS:
        text = source.read_text(encoding="utf-8")
        assert "six_r" not in text, f"{source.name} uses six_r, the answer of graded Problem 1"


def test_each_task_has_a_prediction_with_a_model_answer():
    for source in TASKS:
        cells = nbformat.read(source, as_version=4).cells
        k = next((k for k, c in enumerate(cells) if c.cell_type == "markdown" and "Predict" in c.source), None)
        assert k is not None, f"{source.name} has no 'Predict' question"
        answer = cells[k + 1]
        assert answer.cell_type == "markdown" and "<!-- ### BEGIN SOLUTION -->" in answer.source
        release = {c.id: c for c in nbformat.read(RELEASE / source.name, as_version=4).cells}
        assert release[answer.id].source.strip() == "YOUR ANSWER HERE"


def test_task_3_discussion_comes_before_the_measured_differences():
    cells = nbformat.read(SOURCE / "03_so101_mujoco.ipynb", as_version=4).cells
    ids = [c.id for c in cells]
    measured = next(k for k, c in enumerate(cells) if c.cell_type == "code" and "position error:" in c.source)
    assert ids.index("3d-q") < ids.index("3d-a") < measured
    sol = next(c for c in cells if "def fk_so101_mujoco" in c.source)
    assert _nbgrader(sol).get("solution"), "fk_so101_mujoco is the student's exercise"


# --------------------------------------------------------------------------- labkit.exercises

def _toy():
    from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

    def mark(cell, show=None):
        cell.metadata["labkit"] = {"optional_exercise": "t9_toy", **({"show": show} if show else {})}
        return cell

    return new_notebook(cells=[
        mark(new_markdown_cell("worked text"), "worked"),
        mark(new_markdown_cell("Your turn (optional)"), "exercise"),
        mark(new_code_cell("def f():\n    ### BEGIN SOLUTION\n    return 1\n    ### END SOLUTION")),
        mark(new_code_cell("check(f)"), "exercise"),
        new_code_cell("def g():\n    ### BEGIN SOLUTION\n    return 2\n    ### END SOLUTION"),
    ])


@pytest.mark.parametrize("release, exercise", [("core", False), ("all", True), (["t9_toy"], True),
                                               (["t0_other"], False)])
def test_optional_exercises_preprocessor(release, exercise):
    from labkit.exercises import OptionalExercises

    nb, _ = OptionalExercises(release=release).preprocess(_toy(), {})
    sources = [c.source for c in nb.cells]
    assert ("Your turn (optional)" in sources) is exercise
    assert ("worked text" in sources) is not exercise
    assert ("check(f)" in sources) is exercise
    code = next(s for s in sources if s.startswith("def f"))
    assert ("### BEGIN SOLUTION" in code) is exercise and "return 1" in code
    assert "### BEGIN SOLUTION" in sources[-1], "a core exercise is never touched"


def test_optional_exercises_reject_bad_settings_and_markings():
    from traitlets import TraitError

    from labkit.exercises import OptionalExercises, catalogue

    with pytest.raises(TraitError):
        OptionalExercises(release="some")
    with pytest.raises((TraitError, ValueError), match="not exercise names"):
        OptionalExercises(release=["Exp SE3"])
    nb = _toy()
    nb.cells[2].source = "def f():\n    return 1"
    with pytest.raises(ValueError, match="no '### BEGIN SOLUTION' region"):
        catalogue(nb.cells)
    nb = _toy()
    nb.cells[0].metadata["labkit"]["show"] = "hidden"
    with pytest.raises(ValueError, match="'exercise' or 'worked'"):
        catalogue(nb.cells)


def test_configure_puts_the_preprocessor_before_clear_solutions_once():
    from nbgrader.preprocessors import ClearSolutions
    from traitlets.config import Config

    from labkit.exercises import OptionalExercises, configure

    c = Config()
    configure(c)
    configure(c)
    pre = list(c.GenerateAssignment.preprocessors)
    assert pre.count(OptionalExercises) == 1
    assert pre.index(OptionalExercises) + 1 == pre.index(ClearSolutions)


def test_the_course_config_enables_it():
    config = (REPO / "notebooks" / "nbgrader_config.py").read_text(encoding="utf-8")
    assert "labkit.exercises.configure(c)" in config


def test_every_source_notebook_marks_its_optional_exercises_consistently():
    from labkit.exercises import catalogue

    names = set()
    for source in TASKS:
        found = catalogue(nbformat.read(source, as_version=4).cells)
        for name, entry in found.items():
            assert name.startswith(f"t{source.name[1]}_"), f"{name} in {source.name}"
            assert entry["exercise"], f"{name} has no instructions or self-check"
        names |= set(found)
    for required in ("t0_exp_se3", "t1_screws_3r", "t1_urdf_screws", "t2_mjcf_3r", "t2_render_loop",
                     "t4_columns_by_hand"):
        assert required in names
