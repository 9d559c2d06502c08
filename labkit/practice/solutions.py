"""Worked solutions of the task notebooks' exercises (instructor-only: never published to students).

The notebooks' own solution cells are the reference a student never sees (nbgrader removes
them from the release); this module holds the same solutions as functions, for labkit's
tests of the self-checks (a check must accept the textbook's own algorithm, not only
:mod:`labkit.lie`'s). Listed in :data:`labkit.publish.INSTRUCTOR_ONLY`: the student
repository has no copy, and nothing a student's labkit imports needs it.

* :func:`log_so3_textbook`: Task 0's logarithm on SO(3), by the textbook's three cases.
"""

from __future__ import annotations

import numpy as np

__all__ = ["log_so3_textbook"]


def log_so3_textbook(R) -> np.ndarray:
    """Exponential coordinates ``omega_hat * theta`` (3,) of a rotation ``R`` (3, 3), by the
    textbook's three cases. In case 2 (theta = pi) the axis comes from the column ``k`` of
    ``R + I`` with the largest ``1 + r_kk`` (at a half turn ``1 + r_kk = 2 omega_k^2``, so that
    column is never zero and is the best conditioned)."""
    R = np.asarray(R, dtype=float)
    c = (np.trace(R) - 1) / 2
    if c >= 1:                                    # case 1: R = I, theta = 0
        return np.zeros(3)
    if c <= -1:                                   # case 2: theta = pi
        k = int(np.argmax(np.diag(R)))            # the largest 1 + r_kk
        return np.pi * (R[:, k] + np.eye(3)[:, k]) / np.sqrt(2 * (1 + R[k, k]))
    theta = np.arccos(c)                          # case 3
    W = (R - R.T) / (2 * np.sin(theta))
    return np.array([W[2, 1], W[0, 2], W[1, 0]]) * theta
