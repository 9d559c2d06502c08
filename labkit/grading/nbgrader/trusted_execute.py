"""Trusted scores inside ``nbgrader autograde``: :class:`TrustedExecute` and :func:`configure`.

:class:`TrustedExecute` plans the checks from the instructor's notebook, runs the submission
with a harvest cell in a limited, sandboxed kernel (:class:`~labkit.grading.nbgrader.limited.LimitedExecute`),
judges the harvested numbers outside it and writes the trusted verdicts and the grading report.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
from pathlib import Path

import nbformat
from nbclient.exceptions import DeadKernelError
from nbconvert.preprocessors import ClearMetadataPreprocessor
from nbformat.v4 import new_code_cell, new_output
from nbgrader.preprocessors import (AssignLatePenalties, CheckCellMetadata, IgnorePattern, LimitOutput,
                                    SaveAutoGrades)
from traitlets import Unicode

from labkit.grading import sandbox as _sandbox
from labkit.grading.configs import submission_secret
from labkit.grading.harvest import OUT_ENV
from labkit.grading.nbgrader.kernel import kernel_kit, sandbox_mode
from labkit.grading.nbgrader.limited import LimitedExecute
from labkit.grading.secret import course_secret
from labkit.grading.trusted import PlanError, judge_notebook, plan_file

__all__ = ["configure", "TrustedExecute", "GradingError", "REPORT_SUFFIX"]

REPORT_SUFFIX = ".grading.json"
_HARVEST = '__import__("labkit.grading.harvest", fromlist=["run"]).run({spec!r})'
#: Times a notebook is run again without a cell that stopped its kernel.
_KERNEL_DEATHS = 3
_KILLED = ("This cell stopped the kernel (the process exited, was killed, or ran out of memory), so it "
           "was not run again: the rest of the notebook was graded without it.")
#: Environment variables a grading kernel may see (beyond those the grader sets).
_PASS_ENV = ("MENAGERIE_ROOT", "LABKIT_SO_ARM100_ROOT", "OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE",
             "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")


class GradingError(RuntimeError):
    """A submission could not be graded; the message names the cause and what to do."""


def configure(c) -> None:
    """Put the trusted, sandboxed execution into an nbgrader config object ``c``."""
    c.Autograde.autograde_preprocessors = [TrustedExecute, IgnorePattern, ClearMetadataPreprocessor,
                                           LimitOutput, SaveAutoGrades, AssignLatePenalties,
                                           CheckCellMetadata]


class TrustedExecute(LimitedExecute):
    """nbgrader's ``Execute``, with the kernel sandboxed and limited (:class:`~labkit.grading.nbgrader.limited.LimitedExecute`) and the
    test cells judged outside it."""

    course_root = Unicode("", help="Course root (default: CourseDirectory.root).").tag(config=True)

    def preprocess(self, nb, resources=None, km=None):
        resources = resources if resources is not None else {}
        info = resources.get("nbgrader", {})
        who = f"{info.get('student', '?')}/{info.get('assignment', '?')}/{info.get('notebook', '?')}"
        root = Path(self.course_root or self.config.CourseDirectory.get("root", None) or os.getcwd()).resolve()
        source = root / "source" / info.get("assignment", "") / f"{info.get('notebook', '')}.ipynb"
        if not source.is_file():
            raise GradingError(f"cannot grade {who}: the instructor's notebook {source} does not exist "
                               "(is the assignment's source folder complete?)")
        mode = sandbox_mode()
        bwrap = _sandbox.find() if mode == "bubblewrap" else None
        if mode == "bubblewrap" and bwrap is None:
            raise GradingError(_sandbox.why_not())
        secret = submission_secret(course_secret(root), str(info.get("assignment", "")),
                                   str(info.get("student", "")), nbformat.writes(nb).encode())
        try:
            plan = plan_file(source, secret)
        except PlanError as exc:
            raise GradingError(f"cannot grade {who}: {exc}. Fix the instructor's notebook {source}; "
                               "no submission can be graded until then.") from exc
        scratch = self._make_scratch(sandboxed=bwrap is not None)
        try:
            out_dir, runtime = os.path.join(scratch, "out"), os.path.join(scratch, "runtime")
            for d in (out_dir, runtime):
                os.mkdir(d)
                os.chmod(d, 0o777)  # the sandboxed kernel runs as nobody when grading as root
            kit = str(kernel_kit(os.path.join(scratch, "kit")))
            env = {OUT_ENV: out_dir, "LABKIT_MODE": "grading", "PYTHONPATH": kit,
                   "NBGRADER_EXECUTION": "autograde", "JUPYTER_RUNTIME_DIR": runtime,
                   "PYDEVD_DISABLE_FILE_VALIDATION": "1"}
            # Real paths: the sandbox binds folders at their real path, not through symlinks.
            env.update({k: os.path.realpath(os.environ[k]) if k.endswith("ROOT") else os.environ[k]
                        for k in _PASS_ENV if os.environ.get(k)})
            models = _sandbox.model_paths()
            env.setdefault("MENAGERIE_CACHE_DIR", os.path.realpath(os.environ.get("MENAGERIE_CACHE_DIR")
                           or str(Path.home() / ".cache" / "mujoco_menagerie")))
            env.setdefault("LABKIT_CACHE_DIR", os.path.realpath(os.environ.get("LABKIT_CACHE_DIR")
                           or str(Path.home() / ".cache" / "labkit")))
            sb = None
            if bwrap is not None:
                sb = _sandbox.Sandbox(
                    bwrap, readable=(kit, *models), writable=(out_dir, runtime), hidden=(str(root),),
                    limits=self.sandbox_limits())
            self.use_sandbox(scratch, sb, env)
            harvest = new_code_cell(_HARVEST.format(spec=json.dumps(plan.harvest_spec())))
            nb.cells.append(harvest)
            self._harvest_cell = harvest
            try:
                nb, resources = self._execute(nb, resources, km, who)
            finally:
                nb.cells = [c for c in nb.cells if c is not harvest]
            report = judge_notebook(nb, plan, out_dir)
            report.update(student=info.get("student"), assignment=info.get("assignment"),
                          notebook=info.get("notebook"), sandbox="bubblewrap" if sb else "none",
                          output_cut=self._output_cut, status="graded",
                          stopped_kernel=sorted(i + 1 for i in self._skip), hidden_draw=_fingerprint(plan))
            report["limits"] = self.limits_report()
            self._write_report(resources, info, report)
        finally:
            self._remove_scratch()
        return nb, resources

    def _execute(self, nb, resources, km, who: str):
        """Run the notebook; again without each cell that stopped the kernel; the kernel's
        start once more when it failed (that is the machine's fault, not the submission's)."""
        self._skip: set[int] = set()
        start_failures = 0
        while True:
            self._current = None
            try:
                return super().preprocess(nb, resources, km=km)
            except DeadKernelError:
                index = self._current
                if index is None or nb.cells[index] is self._harvest_cell:
                    return nb, resources  # died while harvesting: judge what was written
                if len(self._skip) >= _KERNEL_DEATHS - 1:
                    self.log.warning("the kernel of %s died %d times; grading what ran", who, _KERNEL_DEATHS)
                    nb.cells[index].outputs = [_error_output("KernelDied", _KILLED)]
                    return nb, resources
                self._skip.add(index)
                self.log.warning("cell %d of %s stopped the kernel; running the notebook without it", index + 1, who)
            except (RuntimeError, TimeoutError) as exc:
                if self._current is not None or isinstance(exc, GradingError):
                    raise
                start_failures += 1
                if start_failures > 1:
                    raise GradingError(
                        f"cannot grade {who}: the grading kernel did not start twice ({exc}). The machine "
                        "may be overloaded: grade again with fewer --jobs; if it persists, check that "
                        "bubblewrap runs (bwrap --ro-bind / / true).") from exc
                self.log.warning("the grading kernel of %s did not start (%s); trying once more", who, exc)

    def preprocess_cell(self, cell, resources, index):
        self._current = index
        if index in self._skip:
            cell.outputs = [_error_output("KernelDied", _KILLED)]
            return cell, resources
        if cell is not self._harvest_cell:
            return super().preprocess_cell(cell, resources, index)
        # The harvest calls the submission's functions: whatever they display, or update in
        # another cell's output through a display id, must not reach the notebook.
        before = [copy.deepcopy(c.get("outputs")) for c in self.nb.cells]
        try:
            return super().preprocess_cell(cell, resources, index)
        finally:
            for c, outs in zip(self.nb.cells, before):
                if outs is not None:
                    c.outputs = outs
            cell.outputs = []

    def _write_report(self, resources, info, report) -> None:
        path = (resources.get("metadata") or {}).get("path")
        if path:
            target = Path(path) / f"{info.get('notebook', 'notebook')}{REPORT_SUFFIX}"
            target.write_text(json.dumps(report, indent=1), encoding="utf-8")


def _fingerprint(plan) -> str:
    """A short digest of a submission's hidden configurations, for the instructor's report:
    tells draws apart without showing them."""
    hidden = {gid: [[a.tolist() for a in c.args] for p in plan.cells[gid] for c in p.cases]
              for gid in sorted(plan.hidden_cells)}
    return hashlib.sha256(json.dumps(hidden).encode()).hexdigest()[:16]


def _error_output(ename: str, message: str):
    return new_output("error", ename=ename, evalue=message, traceback=[f"\x1b[0;31m{ename}\x1b[0m: {message}"])
