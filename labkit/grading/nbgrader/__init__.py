"""nbgrader wiring: a sandboxed kernel and trusted scores inside ``nbgrader autograde``.

``notebooks/nbgrader_config.py`` calls :func:`configure`, which puts :class:`TrustedExecute`
where nbgrader's ``Execute`` preprocessor was, so plain ``nbgrader autograde`` and
``python3 lab.py autograde`` grade the same way. For each submitted notebook it

1. plans the checks from the instructor's notebook in ``source/`` (:mod:`~labkit.grading.trusted`),
   with hidden configurations drawn for this submission alone (the course secret, the
   assignment, the student and the submitted notebook: :func:`~labkit.grading.configs.submission_secret`);
2. adds one harvest cell at the end of the notebook (:mod:`~labkit.grading.harvest`), which
   alone carries the hidden configurations into the kernel, after the submission's own cells;
3. executes the notebook as nbgrader does, but in a kernel that runs inside bubblewrap
   (:mod:`~labkit.grading.sandbox`): no network, none of the course's files but the
   submission's own folder (read-only), labkit without the course's side and the answer key
   (:data:`KERNEL_HIDDEN`), a private size-limited scratch folder, and the limits of
   :class:`LimitedExecute`: memory and process count for the whole sandbox (a cgroup),
   address space, CPU time and file size per process, a time limit per cell and one for the
   whole notebook, and a cap on all the notebook's outputs (tracebacks included). A cell that stops
   the kernel (``os._exit``, a kill, the memory limit) is marked and the notebook is run
   again without it, so it costs only what depends on it; a kernel that does not start is
   retried once before the submission is reported as not graded;
4. removes the harvest cell (whatever it changed in other cells' outputs is undone), judges
   the harvested numbers outside the kernel, and rewrites each test cell's output to the
   trusted verdict — so nbgrader's ``SaveAutoGrades`` stores the trusted score, and the
   feedback shows the trusted messages;
5. writes ``<notebook>.grading.json`` beside the autograded notebook (the instructor's
   report: trusted points, the notebook's own verdict, disagreements).

Every failure of the grading itself raises :class:`GradingError`, whose message names the
cause and what to do.

Without a working bubblewrap it refuses, naming what to install, unless
``LABKIT_GRADING_SANDBOX=none`` (``lab.py autograde --no-sandbox``) says to grade unprotected.
Where no cgroup can be made (:func:`labkit.grading.sandbox.limits_warning` says why and what
to set up) it grades with per-process limits only and says so in the log and the report,
or refuses with ``c.TrustedExecute.require_sandbox_limits = True``.

Submodules:

* :mod:`~labkit.grading.nbgrader.kernel` — the kernel's side: :func:`kernel_kit`,
  :data:`KERNEL_HIDDEN`, :class:`SandboxedKernelManager`, :func:`sandbox_mode`;
* :mod:`~labkit.grading.nbgrader.limited` — :class:`LimitedExecute`, the limits of a notebook's run;
* :mod:`~labkit.grading.nbgrader.trusted_execute` — :class:`TrustedExecute` (steps 1-5 above),
  :func:`configure`, :class:`GradingError`.
"""

from labkit.grading.nbgrader.kernel import KERNEL_HIDDEN, SANDBOX_ENV, SandboxedKernelManager, kernel_kit, sandbox_mode
from labkit.grading.nbgrader.limited import LimitedExecute
from labkit.grading.nbgrader.trusted_execute import REPORT_SUFFIX, GradingError, TrustedExecute, configure

__all__ = ["configure", "TrustedExecute", "LimitedExecute", "SandboxedKernelManager", "GradingError", "kernel_kit",
           "KERNEL_HIDDEN", "SANDBOX_ENV", "REPORT_SUFFIX", "sandbox_mode"]
