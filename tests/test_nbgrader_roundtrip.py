"""The graded problems through nbgrader: release, submissions, autograde, gradebook, feedback.

Works on a temporary copy of the course (``notebooks/nbgrader_config.py`` and
``source/lab2_problems``), so the checkout's gradebook and folders are never touched.
The submissions are made from the freshly generated release by filling its stubs (see
``tests/fixtures/submissions/variants.py``): the reference solution, the blank
release, a chatty but correct one, and broken ones (degrees, wrong sign, endless loop,
exception, wrong shape). Scores are read from the gradebook; feedback from the
autograded notebooks and the generated HTML.

The round trip takes ~50 s on 2 cores (the endless loop alone waits for the 30 s cell
timeout), hence ``slow``; the release checks are fast.
"""

from __future__ import annotations

import csv
import re
import shutil
import sys
from pathlib import Path

import nbformat
import pytest

from labkit import course

REPO = Path(__file__).resolve().parents[1]
COURSE = REPO / "notebooks"
ASSIGNMENT = "lab2_problems"
COMMITTED_RELEASE = COURSE / "release" / ASSIGNMENT / "problems.ipynb"
SOURCE = COURSE / "source" / ASSIGNMENT / "problems.ipynb"

sys.path.insert(0, str(Path(__file__).parent / "fixtures" / "submissions"))
import variants  # noqa: E402

_ANSI = re.compile(r"\x1b\[[0-9;]*m")


@pytest.fixture(scope="module")
def course_copy(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("course")
    shutil.copy(COURSE / "nbgrader_config.py", root / "nbgrader_config.py")
    shutil.copytree(COURSE / "source" / ASSIGNMENT, root / "source" / ASSIGNMENT)
    course.release(ASSIGNMENT, root)
    return root


# --------------------------------------------------------------------------- the release

def test_committed_release_has_no_solutions_hidden_tests_or_outputs():
    text = COMMITTED_RELEASE.read_text(encoding="utf-8")
    for marker in ("BEGIN SOLUTION", "END SOLUTION", "BEGIN HIDDEN TESTS", "END HIDDEN TESTS",
                   "random_configs", "lk.exp_se3(S_list[:, i], theta[i])", "lk.adjoint(T) @ S_list",
                   "data.site_xmat[site]"):  # the last three: lines of the reference solutions
        assert marker not in text, f"{marker!r} leaked into the student release"
    nb = nbformat.read(COMMITTED_RELEASE, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(not c.outputs and c.execution_count is None for c in code)
    stubs = sum(c.source.count("raise NotImplementedError()") for c in code)
    assert stubs == 5  # screws_6r, fk_6r_poe, the UR5e model cell, fk_ur5e_mujoco, jacobian_6r_space
    points = {c.metadata["nbgrader"]["grade_id"]: c.metadata["nbgrader"]["points"]
              for c in code if c.metadata.get("nbgrader", {}).get("grade")}
    assert points == {"p1_visible": 4, "p1_hidden": 6, "p2_visible": 4, "p2_hidden": 6,
                      "p3_visible": 4, "p3_hidden": 6}
    assert all(c.metadata["nbgrader"]["locked"] for c in code if c.metadata.get("nbgrader", {}).get("grade"))


def test_fixture_submissions_fill_every_stub(course_copy):
    release = nbformat.read(course_copy / "release" / ASSIGNMENT / "problems.ipynb", as_version=4)
    source = nbformat.read(SOURCE, as_version=4)
    filled = variants.make("solution", release, source)
    assert not any("NotImplementedError" in c.source for c in filled.cells if c.cell_type == "code")


# --------------------------------------------------------------------------- the round trip

def _test_outputs(path: Path) -> dict[str, str]:
    """Text of each graded cell's outputs (error messages included), by grade id."""
    nb = nbformat.read(path, as_version=4)
    out = {}
    for c in nb.cells:
        gid = c.metadata.get("nbgrader", {}).get("grade_id")
        if c.cell_type != "code" or not c.metadata.get("nbgrader", {}).get("grade"):
            continue
        parts = []
        for o in c.outputs:
            if o.output_type == "error":
                parts.append(_ANSI.sub("", "\n".join(o.traceback)))
            elif o.output_type == "stream":
                parts.append(f"[{o.name}] {o.text}")
        out[gid] = "\n".join(parts)
    return out


@pytest.mark.slow
def test_round_trip(course_copy, tmp_path):
    root = course_copy
    release_nb = root / "release" / ASSIGNMENT / "problems.ipynb"
    # Students' downloads, collected the way an instructor would: <id>.ipynb and <id>/<any>.ipynb.
    downloads = tmp_path / "downloads"
    ids = variants.write_all(release_nb, SOURCE, downloads / "_staging")
    for sid in ids:
        src = downloads / "_staging" / sid / ASSIGNMENT / "problems.ipynb"
        if sid == "chatty":
            (downloads / sid).mkdir(parents=True)
            shutil.copy(src, downloads / sid / "Copy of problems.ipynb")
        else:
            shutil.copy(src, downloads / f"{sid}.ipynb")
    shutil.copy(SOURCE, downloads / "source_notebook.ipynb")  # the instructor version itself
    (downloads / "truncated.ipynb").write_text("{", encoding="utf-8")
    shutil.rmtree(downloads / "_staging")
    done, skipped = course.collect(downloads, ASSIGNMENT, root)
    assert sorted(c.student for c in done) == sorted(ids + ["source_notebook"])
    assert len(skipped) == 1 and "truncated.ipynb: not a readable notebook" in skipped[0]

    result = course.autograde(ASSIGNMENT, root, jobs=2, progress=False)
    assert all(r["ok"] for r in result.values()), result

    # Scores, from the gradebook.
    table = course.scores(ASSIGNMENT, root)
    expected = {name: spec["scores"] for name, spec in variants.VARIANTS.items()}
    expected["source_notebook"] = {"p1": 10, "p2": 10, "p3": 10}
    got = {s: {p: v[0] for p, v in row["problems"].items()} for s, row in table.items()}
    assert got == expected
    assert all(row["max_score"] == 30 for row in table.values())
    assert table["solution"]["score"] == 30 and table["blank"]["score"] == 0

    # Feedback in the autograded notebooks names the cause; passing cells wrote no stderr.
    for name, spec in variants.VARIANTS.items():
        outputs = _test_outputs(root / "autograded" / name / ASSIGNMENT / "problems.ipynb")
        for gid, phrases in spec["feedback"].items():
            for phrase in phrases:
                assert phrase in outputs[gid], f"{name}/{gid}: {phrase!r} not in\n{outputs[gid]}"
        for gid, text in outputs.items():
            assert "[stderr]" not in text, f"{name}/{gid} wrote to stderr:\n{text}"
    chatty = _test_outputs(root / "autograded" / "chatty" / ASSIGNMENT / "problems.ipynb")
    assert all("correct at all" in text for text in chatty.values())

    # Feedback pages for two broken submissions: the message, the points, no hidden test code.
    pages = course.feedback(ASSIGNMENT, root, students=["degrees", "wrong_sign"], progress=False)
    assert len(pages) == 2
    html = {p.parts[-3]: p.read_text(encoding="utf-8") for p in pages}
    assert "converted from degrees to radians" in html["degrees"]
    assert "v = -omega x q" in html["wrong_sign"]
    for page in html.values():
        assert "Score: 20.0 / 30.0" in page
        assert "random_configs" not in page and "BEGIN HIDDEN TESTS" not in page

    # Export: one row per student, per-problem columns that add up.
    path = course.export_grades(ASSIGNMENT, root)
    with open(path, newline="") as fh:
        rows = {r["student_id"]: r for r in csv.DictReader(fh)}
    assert set(rows) == set(expected)
    assert rows["degrees"]["p1"] == "0" and rows["degrees"]["score"] == "20"
    for r in rows.values():
        assert float(r["p1"]) + float(r["p2"]) + float(r["p3"]) == float(r["score"])
