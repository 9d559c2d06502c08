"""Every notebook of the lab runs headless here, as ``python3 lab.py --headless`` runs it.

The exercises are still blank in a fresh clone: those cells, the self-checks and test
cells after them, and the cells that call a function not written yet fail as they would
for a student who has not started; any other failure is a broken notebook or setup
(:func:`labkit.execute.unexpected_errors`). The notebooks are the ones ``lab.toml`` lists.
"""

from __future__ import annotations

import pytest

from labkit import execute, lab_info

LAB = lab_info.current()
PATHS = LAB.paths()


def test_lab_toml_lists_the_notebooks_here():
    assert sorted(PATHS) == execute.release_notebooks(LAB), "lab.toml's [[notebooks]] and the folder differ"


@pytest.mark.slow
@pytest.mark.parametrize("path", PATHS, ids=[p.stem for p in PATHS])
def test_notebook_runs_headless(path):
    nb, seconds, error = execute.execute(path)
    assert error is None, f"{path.name}: {error}"
    assert execute.blank_exercises(nb) > 0, f"{path.name}: no exercise left to do in the students' version"
