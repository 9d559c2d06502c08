"""autograde's bookkeeping without kernels: machinery failures are retried, a submission that
could not be graded is *not graded* with its cause everywhere (never 0/30), and the trusted
grader's ``<notebook>.grading.json`` status is read.

nbgrader's API is replaced by a stand-in in the worker processes (they are forked from
this one, so they inherit it); the real thing runs in test_course_week.py and test_hub.py.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from labkit.course import Course, exports, grades
from labkit.course import autograde as ag
from labkit.course.commands import main

REPO = Path(__file__).resolve().parents[1]
ASSIGNMENT = "lab2_problems"


class FakeApi:
    """``autograde`` as nbgrader's API answers it: a kernel that starts late once for ``slow``,
    a changed test cell for ``tamper``, success otherwise (attempts counted in files)."""

    def __init__(self, root: Path):
        self.root = root

    def autograde(self, assignment, student, force=True, create=True):
        tries = self.root / f"tries-{student}"
        n = int(tries.read_text()) + 1 if tries.exists() else 1
        tries.write_text(str(n))
        if student == "slow" and n == 1:
            return {"success": False, "log": "[ERROR] There was an error processing assignment: x\n"
                    "RuntimeError: Kernel didn't respond in 60 seconds\n", "error": "NbGraderException: Please see"}
        if student == "tamper":
            return {"success": False, "log": "RuntimeError: Inconsistent checksums for cell p1_visible\n",
                    "error": "nbgrader.apps.baseapp.NbGraderException: Please see the above traceback"}
        folder = self.root / "autograded" / student / assignment
        folder.mkdir(parents=True, exist_ok=True)
        report = {"notebook": "problems", "flags": [], "sandbox": "bubblewrap"}
        if student == "odd":
            report.update(status="not graded", cause="cell p2_visible: P2_FRAME is not a string; ask for a fix")
        (folder / "problems.grading.json").write_text(json.dumps(report))
        return {"success": True, "log": ""}


@pytest.fixture
def course(tmp_path, monkeypatch) -> Course:
    root = tmp_path / "course"
    (root / "source").mkdir(parents=True)
    shutil.copy(REPO / "notebooks" / "nbgrader_config.py", root / "nbgrader_config.py")
    shutil.copytree(REPO / "notebooks" / "source" / ASSIGNMENT, root / "source" / ASSIGNMENT)
    for s in ("ok", "slow", "tamper", "odd"):
        folder = root / "submitted" / s / ASSIGNMENT
        folder.mkdir(parents=True)
        shutil.copy(root / "source" / ASSIGNMENT / "problems.ipynb", folder / "problems.ipynb")
    monkeypatch.setattr(Course, "api", lambda self: FakeApi(self.root))
    monkeypatch.setattr(Course, "gradebook_assignments", lambda self: {ASSIGNMENT})
    monkeypatch.setattr(Course, "sync_duedate", lambda self, a: None)
    monkeypatch.setattr(ag, "preflight", lambda course, assignment: [])
    return Course(root)


def test_machinery_is_retried_and_causes_are_kept(course):
    run = ag.autograde(course, ASSIGNMENT, jobs=2, progress=False)
    by = run.reports
    assert by["slow"].graded and by["slow"].attempts == 2            # the late kernel: tried again
    assert not by["tamper"].graded and by["tamper"].attempts == 1    # the submission's fault: not retried
    assert "checksum mismatch" in by["tamper"].cause and "p1_visible" in by["tamper"].cause
    assert not by["odd"].graded and "P2_FRAME is not a string" in by["odd"].cause
    assert by["ok"].graded and by["ok"].sandbox == ["bubblewrap"]
    log = (course.root / ag.LOG_FILE).read_text()
    assert "Inconsistent checksums for cell p1_visible" in log  # the full story is somewhere

    st = grades.status(course, ASSIGNMENT)
    states = {r.student: (r.state, r.not_graded.cause if r.not_graded else "") for r in st.rows}
    assert states["tamper"][0] == "not graded" and "checksum mismatch" in states["tamper"][1]
    assert states["odd"][0] == "not graded"
    path = exports.grades_csv(course, ASSIGNMENT).path
    rows = {r["student_id"]: r for r in csv.DictReader(open(path, newline=""))}
    assert rows["tamper"]["final_score"] == "" and rows["tamper"]["status"].startswith("not graded: checksum")

    # Graded later (the cause fixed): the record goes.
    (course.root / "tries-tamper").unlink()
    grades.record_outcomes(course, ASSIGNMENT, ["tamper"], {})
    assert "tamper" not in grades.not_graded(course, ASSIGNMENT)


def test_the_command_lists_not_graded_never_as_zero(course, capsys):
    rc = main(["autograde", "--course", str(course.root), "--jobs", "1"])
    out = capsys.readouterr()
    assert rc == 1
    assert "NOT GRADED tamper: checksum mismatch" in out.err
    line = next(l for l in out.out.splitlines() if l.strip().startswith("tamper"))
    assert "checksum mismatch" in line and "/30" not in line
