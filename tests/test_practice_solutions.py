"""The exercises' worked solutions (instructor-only) pass their own self-checks.

Not one of the student repository's tests: ``labkit.practice.solutions`` is not published.
"""

from __future__ import annotations

import numpy as np

from labkit import lie, practice, publish
from labkit.practice.solutions import log_so3_textbook


def _out(capsys, fn, *args) -> str:
    fn(*args)
    return capsys.readouterr().out


def test_textbook_log_passes_its_own_check(capsys):
    assert "correct in all three cases" in _out(capsys, practice.check_log_so3, log_so3_textbook)


def test_textbook_log_inverts_exp_away_from_the_edges():
    rng = np.random.default_rng(3)
    for _ in range(20):
        w = rng.normal(size=3)
        r = w / np.linalg.norm(w) * rng.uniform(0.1, 3.0)
        np.testing.assert_allclose(log_so3_textbook(lie.exp_so3(r)), r, atol=1e-9)


def test_textbook_log_takes_the_largest_diagonal_at_a_half_turn_in_the_xy_plane():
    R = lie.exp_so3(np.pi * np.array([0.6, 0.8, 0.0]))
    assert abs(1 + R[2, 2]) < 1e-12                       # 1 + r33 = 2 omega_z^2 = 0
    r = log_so3_textbook(R)
    assert np.allclose(np.abs(r), np.pi * np.array([0.6, 0.8, 0.0]), atol=1e-12)


def test_the_solutions_are_instructor_only():
    assert "labkit/practice/solutions.py" in publish.INSTRUCTOR_ONLY
    assert "tests/test_practice_solutions.py" not in publish.STUDENT_TESTS
