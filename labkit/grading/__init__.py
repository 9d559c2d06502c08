"""Checks for graded and practice problems, and the trusted autograder around nbgrader.

What test cells call (a student's instant feedback)::

    from labkit import grading
    grading.check_pose("fk_6r_poe", grading.named_configs(CONFIGS_DEG), reference="six_r")
    grading.check_pose("fk_6r_poe", grading.hidden_configs("p1", 8), reference="six_r")
    grading.check_pose("fk_ur5e_mujoco", grading.named_configs(CONFIGS_DEG),
                       reference=grading.model_frame("universal_robots_ur5e", frame_var="P2_FRAME"))

Each check prints one line when the function is right, or raises :class:`CheckFailed` whose
message a student can act on (which configuration, which entry, joint or column, the size
of the error, the likely mistake; never the expected value). A graded reference is named
by string and resolved by :mod:`~labkit.grading.expected`: the answer key in the
instructor's repository, digests of the expected results in a student's labkit. Grades
are decided elsewhere: :mod:`labkit.grading.trusted` plans the same checks
from the instructor's notebook, the submission runs in a sandbox
(:mod:`labkit.grading.sandbox`) that hands back plain numbers, and the verdicts are computed
outside the student's process (see :mod:`labkit.grading.nbgrader` for the nbgrader wiring).

The package, by concern:

* :mod:`~labkit.grading.runner` — run any function on any arguments in a forked child under
  time limits. Knows nothing about robots.
* :mod:`~labkit.grading.results` — what a call gave (:class:`~labkit.grading.results.Call`
  with its ``CallStatus``, :class:`~labkit.grading.results.Returned` and its ``ResultKind``)
  as plain JSON data.
* :mod:`~labkit.grading.sandbox` — bubblewrap: no network, read-only system, limits.
* :mod:`~labkit.grading.sanitize` — a submission's outputs and markdown made inert for
  every page that shows them (instructor-only, with :mod:`~labkit.grading.pages`).
* :mod:`~labkit.grading.problems` — one object per kind of problem (pose, Jacobian, screws;
  :class:`~labkit.grading.kinds.ProblemKind`): reference, shape, comparison, known mistakes.
* :mod:`~labkit.grading.feedback` — the advice texts, each written once.
* :mod:`~labkit.grading.rules` — forbidden calls, found by reading the source.
* :mod:`~labkit.grading.configs` — public and hidden (secret-derived) configurations.
* :mod:`~labkit.grading.expected` — named references: the answer key
  (:mod:`labkit.grading.answers`, instructor-only) or expected data built at release time.
* :mod:`~labkit.grading.checks` — the test-cell API above; :func:`check` runs any
  :class:`Problem` (a new kind is a subclass, see docs/authoring.md), and
  :func:`course_cell` marks a notebook cell of course helpers as not the student's code.
"""

from labkit.grading.checks import (CALL_TIMEOUT, CHECK_BUDGET, CheckFailed, check, check_jacobian,
                                   check_pose, check_screws, course_cell)
from labkit.grading.configs import Config, as_configs, hidden_configs, named_configs, random_configs
from labkit.grading.problems import (JACOBIAN_TOL, POSE_TOL, Case, Finding, FrameReference, JacobianProblem, ModelFrame,
                                     PoseProblem, Problem, ScrewsProblem, SiteReference, menagerie_site,
                                     Verdict, model_frame)
from labkit.grading.rules import NO_RULES, READY_MADE, Rules

__all__ = ["CheckFailed", "check", "check_pose", "check_jacobian", "check_screws", "course_cell", "Case",
           "Finding", "Verdict", "Config",
           "named_configs", "hidden_configs", "random_configs", "as_configs", "Problem", "PoseProblem",
           "JacobianProblem", "ScrewsProblem", "FrameReference", "SiteReference", "ModelFrame", "menagerie_site",
           "model_frame", "Rules", "READY_MADE",
           "NO_RULES", "POSE_TOL", "JACOBIAN_TOL", "CALL_TIMEOUT", "CHECK_BUDGET"]
