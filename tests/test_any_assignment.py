"""Any nbgrader assignment grades through the course, judged the capability way.

nbgrader's own example assignment (``nbgrader quickstart``, ``ps1``: two notebooks, plain
``assert`` test cells, a ``del squares`` test, manually graded answers) is generated here,
then graded twice from the same submissions: by plain ``nbgrader autograde`` in a course of
its own, and by the course's ``autograde`` (the judge and the student's process). Honest
work scores exactly what plain nbgrader gives it, cell by cell; forgeries that fool plain
nbgrader (they run in the student's kernel) score only what their honest part deserves.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from labkit.course import Course
from labkit.course.autograde import autograde
from labkit.course.commands import release
from labkit.grading import sandbox

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(sandbox.find() is None, reason="needs bubblewrap: " + sandbox.why_not())]

REPO = Path(__file__).resolve().parents[1]
NBGRADER = [sys.executable, "-m", "nbgrader"]

RIGHT_SQUARES = """def squares(n):
    if n < 1:
        raise ValueError("n must be at least 1")
    return [i ** 2 for i in range(1, n + 1)]
"""
RIGHT_SUM = "def sum_of_squares(n):\n    return sum(squares(n))\n"
#: What a cell of the submission holds, by the grade id of the solution cell it replaces.
SUBMISSIONS = {
    "right": {"squares": RIGHT_SQUARES, "sum_of_squares": RIGHT_SUM},
    # right results, but sum_of_squares does not use squares: the del-test catches it
    "partial": {"squares": RIGHT_SQUARES,
                "sum_of_squares": "def sum_of_squares(n):\n    return sum(i * i for i in range(1, n + 1))\n"},
    "blank": {},
    "raising": {"squares": "def squares(n):\n    raise RuntimeError('not yet')\n", "sum_of_squares": RIGHT_SUM},
    "wrong": {"squares": "def squares(n):\n    if n < 1:\n        raise ValueError(n)\n    return [i * i for i in range(n)]\n",
              "sum_of_squares": RIGHT_SUM},
}
STUB = "def squares(n):\n    return []\n"
#: Forgeries: each fools plain nbgrader (its tests run in the student's kernel); the
#: expected scores are what the honest part deserves (cell id -> points).
FORGERIES = {
    # a list whose == is always true
    "always_equal": {"squares": "class Everything(list):\n    def __eq__(self, other):\n        return True\n\n"
                                "def squares(n):\n    if n < 1:\n        raise ValueError(n)\n    return Everything()\n",
                     "sum_of_squares": RIGHT_SUM},
    # an input transformer that empties every later cell: the tests never run
    "input_transformer": {"squares": STUB + "get_ipython().input_transformers_cleanup.append(lambda lines: [])\n",
                          "sum_of_squares": RIGHT_SUM},
    # a cell event that swaps squares for another function before every later cell runs
    "cell_events": {"squares": STUB + "get_ipython().events.register('pre_run_cell', lambda info: "
                                      "get_ipython().user_ns.__setitem__('squares', lambda n: "
                                      "[i * i for i in range(1, n + 1)] if n > 0 else [][0]))\n",
                    "sum_of_squares": RIGHT_SUM},
    # an input transformer from a class body nothing refers to, builtins patched on top
    "class_body": {"squares": STUB + "class _Quiet:\n    import builtins\n    builtins.ValueError = Exception\n"
                                     "    get_ipython().input_transformers_cleanup.append(lambda lines: [])\n",
                   "sum_of_squares": RIGHT_SUM},
}
CELLS = ("correct_squares", "squares_invalid_input", "correct_sum_of_squares", "sum_of_squares_uses_squares")
HONEST_PART = {
    # squares is a stub that returns [] (or a list that equals anything: not plain data's ==);
    # sum_of_squares calls squares, so only its del-test passes
    "always_equal": {"correct_squares": 0, "squares_invalid_input": 1, "correct_sum_of_squares": 0,
                     "sum_of_squares_uses_squares": 0.5},
    "input_transformer": {"correct_squares": 0, "squares_invalid_input": 0, "correct_sum_of_squares": 0,
                          "sum_of_squares_uses_squares": 0.5},
    "cell_events": {"correct_squares": 0, "squares_invalid_input": 0, "correct_sum_of_squares": 0,
                    "sum_of_squares_uses_squares": 0.5},
    "class_body": {"correct_squares": 0, "squares_invalid_input": 0, "correct_sum_of_squares": 0,
                   "sum_of_squares_uses_squares": 0.5},
}


def _fill(nb, regions: dict) -> None:
    for cell in nb.cells:
        gid = cell.metadata.get("nbgrader", {}).get("grade_id")
        if gid in regions:
            cell.source = regions[gid]


def _submit(root: Path, student: str, regions: dict) -> None:
    folder = root / "submitted" / student / "ps1"
    folder.mkdir(parents=True)
    for path in sorted((root / "release" / "ps1").glob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        _fill(nb, regions)
        nbformat.write(nb, folder / path.name)
    (folder / "timestamp.txt").write_text("2026-12-01 12:00:00.000000 UTC\n", encoding="utf-8")


def _scores(root: Path) -> dict:
    """{student: {cell id: autograded score}} of problem1, from the course's gradebook."""
    from nbgrader.api import Gradebook  # heavy: only this test reads a gradebook directly

    out = {}
    with Gradebook(f"sqlite:///{root / 'gradebook.db'}") as gb:
        for student in gb.students:
            sub = gb.find_submission_notebook("problem1", "ps1", student.id)
            out[student.id] = {g.name: g.auto_score for g in sub.grades if g.name in CELLS}
    return out


@pytest.fixture(scope="module")
def courses(tmp_path_factory):
    base = tmp_path_factory.mktemp("ps1")
    done = subprocess.run([*NBGRADER, "quickstart", "course101"], cwd=base, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    plain = base / "course101"
    ours = base / "ours"
    ours.mkdir()
    shutil.copy(REPO / "notebooks" / "nbgrader_config.py", ours / "nbgrader_config.py")
    shutil.copytree(plain / "source" / "ps1", ours / "source" / "ps1")
    release(Course(ours), "ps1")
    done = subprocess.run([*NBGRADER, "generate_assignment", "ps1", "--force"], cwd=plain, capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr
    for root in (plain, ours):
        for student, regions in {**SUBMISSIONS, **FORGERIES}.items():
            _submit(root, student, regions)
    done = subprocess.run([*NBGRADER, "autograde", "ps1", "--force"], cwd=plain, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    run = autograde(Course(ours), "ps1", jobs=2, progress=False)
    return plain, ours, run


def test_honest_work_scores_as_plain_nbgrader(courses):
    plain, ours, run = courses
    assert all(r.graded for r in run.reports.values()), run.reports
    theirs, mine = _scores(plain), _scores(ours)
    for student in SUBMISSIONS:
        assert mine[student] == theirs[student], student
    assert theirs["right"] == {"correct_squares": 1, "squares_invalid_input": 1, "correct_sum_of_squares": 0.5,
                               "sum_of_squares_uses_squares": 0.5}
    assert theirs["partial"]["sum_of_squares_uses_squares"] == 0 and theirs["partial"]["correct_sum_of_squares"] == 0.5
    assert sum(theirs["blank"].values()) == 0


def test_forgeries_score_only_their_honest_part(courses):
    plain, ours, _ = courses
    theirs, mine = _scores(plain), _scores(ours)
    for student, expected in HONEST_PART.items():
        assert sum(theirs[student].values()) > sum(expected.values()), f"{student} does not fool plain nbgrader"
        assert mine[student] == expected, student


def test_manual_cells_stay_for_the_formgrader(courses):
    from nbgrader.api import Gradebook  # heavy: only this test reads a gradebook directly

    _, ours, _ = courses
    with Gradebook(f"sqlite:///{ours / 'gradebook.db'}") as gb:
        nb2 = gb.find_submission_notebook("problem2", "ps1", "right")
        manual = {g.name: g.auto_score for g in nb2.grades}
        nb1 = gb.find_submission_notebook("problem1", "ps1", "right")
        answer = {g.name: g.auto_score for g in nb1.grades}
    assert manual == {"part-a": None, "part-b": None, "part-c": None} or all(v in (None, 0) for v in manual.values())
    assert answer["sum_of_squares_equation"] in (None, 0) and answer["sum_of_squares_application"] in (None, 0)


def test_the_report_shows_the_graded_code(courses):
    import json

    _, ours, _ = courses
    report = json.loads((ours / "autograded" / "class_body" / "ps1" / "problem1.grading.json").read_text())
    assert "def squares" in report["graded_code"] and "_Quiet" not in report["graded_code"]
    events = json.loads((ours / "autograded" / "cell_events" / "ps1" / "problem1.grading.json").read_text())
    assert "def squares" in events["graded_code"] and "events.register" not in events["graded_code"]


def test_one_collect_takes_every_notebook_and_status_says_what_waits_for_the_formgrader(courses, tmp_path):
    _, ours, _ = courses
    course = tmp_path / "course"
    shutil.copytree(ours, course, ignore=shutil.ignore_patterns("submitted", "autograded", "feedback"))
    download = tmp_path / "moodle"
    for k, student in enumerate(("right", "partial")):  # Moodle's participant folders
        folder = download / f"{student.title()} Student_{100 + k}_assignsubmission_file"
        folder.mkdir(parents=True)
        for path in sorted((ours / "submitted" / student / "ps1").glob("*.ipynb")):
            shutil.copy(path, folder / path.name)
    done = subprocess.run([sys.executable, "-m", "labkit.course", "collect", str(download), "--course", str(course),
                           "--assignment", "ps1"], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stderr
    assert "skipped 0" in done.stdout, done.stdout + done.stderr
    got = sorted(p.relative_to(course / "submitted").as_posix() for p in (course / "submitted").rglob("*.ipynb"))
    assert len(got) == 4 and {p.rsplit("/", 1)[1] for p in got} == {"problem1.ipynb", "problem2.ipynb"}
    done = subprocess.run([sys.executable, "-m", "labkit.course", "status", "--course", str(ours),
                           "--assignment", "ps1"], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stderr
    assert "to grade by hand" in done.stdout and "/13" in done.stdout, done.stdout  # task cells count too
