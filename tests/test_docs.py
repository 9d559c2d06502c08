"""Every command the READMEs and the docs of this repository show is run by a named test.

A ```bash block's lines (comments dropped) must each match one pattern below, and the
test it names must exist; a new command in the docs without a test fails here.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from labkit import lab_info, publish

REPO = Path(__file__).resolve().parents[1]
#: The student README is checked as published (its template has placeholders).
STUDENT_README = "README.md of the student repository"
DOCS = ["README.md", STUDENT_README, "docs/students.md", "docs/developers.md", "docs/configuration.md"]
CLONE = "tests/test_publish.py::test_a_clone_of_the_student_repository_works"
#: command pattern -> the test that runs it (or its exact equivalent).
COVERED = {
    r"python3 lab\.py": "tests/test_execute.py::test_lab_without_display_prints_the_url",
    r"python3 lab\.py test( .*)?": CLONE,
    r"python3 lab\.py --headless": CLONE,
    r"python3 lab\.py --headless --solutions": "tests/test_execute.py::test_site_is_the_students_unless_solutions_and_then_says_so",
    r"python3 lab\.py publish \S+": "tests/test_publish.py::test_publish_command",
    r"git clone \S+": CLONE,
    r"cd \S+": CLONE,
    r"export (MENAGERIE_ROOT|LABKIT_SO_ARM100_ROOT)=\S+": CLONE,
    r"\.venv/bin/python -m pytest( -m \"not slow\")?( tests/\S+)?( -q)?": "tests/test_doctests.py::test_plain_pytest_doctest_modules_passes",
    r"\.venv/bin/python -m pytest --doctest-modules labkit": "tests/test_doctests.py::test_plain_pytest_doctest_modules_passes",
    r"python -m labkit\.publish --readme": "tests/test_publish.py::test_instructor_readme_table_is_lab_toml",
    r"python benchmarks/bench_\w+\.py": "tests/test_docs.py::test_benchmark_scripts_exist",
}


def _commands(doc: str) -> list[str]:
    if doc == STUDENT_README:
        text = publish.student_readme(lab_info.load(REPO / lab_info.LAB_FILE))
    else:
        text = (REPO / doc).read_text(encoding="utf-8")
    lines = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.DOTALL):
        for line in block.splitlines():
            line = line.split("  #")[0].split(" # ")[0].strip()
            if line and not line.startswith("#"):
                lines.append(line)
    return lines


def _test_exists(node: str) -> bool:
    path, name = node.split("::")
    tree = ast.parse((REPO / path).read_text(encoding="utf-8"))
    return any(isinstance(n, ast.FunctionDef) and n.name == name for n in tree.body)


@pytest.mark.parametrize("doc", DOCS)
def test_every_command_shown_is_run_by_a_test(doc):
    commands = _commands(doc)
    uncovered = [c for c in commands if not any(re.fullmatch(p, c) for p in COVERED)]
    assert not uncovered, f"{doc}: commands no test runs (add one, and its line in COVERED): {uncovered}"


def test_the_named_tests_exist():
    missing = sorted({node for node in COVERED.values() if not _test_exists(node)})
    assert not missing, missing


def test_the_docs_show_the_commands_readers_need():
    assert {"python3 lab.py", "python3 lab.py test"} <= set(_commands("README.md"))
    student = _commands(STUDENT_README)
    assert any(c.startswith("git clone ") for c in student) and "python3 lab.py" in student


def test_benchmark_scripts_exist():
    for doc in DOCS:
        for command in _commands(doc):
            if command.startswith("python benchmarks/"):
                assert (REPO / command.split()[1]).is_file(), command
