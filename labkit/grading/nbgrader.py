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
   (:data:`KERNEL_HIDDEN`), a private scratch folder, memory, CPU, file-size and process
   limits; output beyond :attr:`TrustedExecute.max_output_kb` is dropped. A cell that stops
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
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import nbformat
from jupyter_client.manager import AsyncKernelManager
from nbclient.exceptions import DeadKernelError
from nbformat.v4 import new_code_cell, new_output
from nbgrader.preprocessors import Execute
from traitlets import Integer, Unicode

import labkit
from labkit.grading import sandbox as _sandbox
from labkit.grading.configs import SECRET_ENV, submission_secret
from labkit.grading.harvest import OUT_ENV
from labkit.grading.secret import course_secret
from labkit.grading.trusted import PlanError, judge_notebook, plan_file
from labkit.publish import INSTRUCTOR_ONLY

__all__ = ["configure", "TrustedExecute", "SandboxedKernelManager", "GradingError", "kernel_kit",
           "KERNEL_HIDDEN", "SANDBOX_ENV", "REPORT_SUFFIX"]

SANDBOX_ENV = "LABKIT_GRADING_SANDBOX"
REPORT_SUFFIX = ".grading.json"
_HARVEST = '__import__("labkit.grading.harvest", fromlist=["run"]).run({spec!r})'
#: Parts of labkit (relative to its folder) that a graded kernel does not see: what students
#: never get (the course's side, the answer key), except the harvest, which runs there.
KERNEL_HIDDEN = tuple(p.removeprefix("labkit/").rstrip("/") for p in INSTRUCTOR_ONLY
                      if p != "labkit/grading/harvest.py")
#: Times a notebook is run again without a cell that stopped its kernel.
_KERNEL_DEATHS = 3
_KILLED = ("This cell stopped the kernel (the process exited, was killed, or ran out of memory), so it "
           "was not run again: the rest of the notebook was graded without it.")


class GradingError(RuntimeError):
    """A submission could not be graded; the message names the cause and what to do."""


def kernel_kit(dest) -> Path:
    """Copy labkit without :data:`KERNEL_HIDDEN` into ``dest/labkit``; returns ``dest``.

    The graded kernel imports labkit from this copy (first on its ``PYTHONPATH``), bound
    read-only: it has the student's tools and the harvest, not the course or the answers.
    """
    src = Path(labkit.__file__).resolve().parent
    dest = Path(dest)
    hidden = {src / h for h in KERNEL_HIDDEN}

    def ignore(folder, names):
        return [n for n in names if n == "__pycache__" or Path(folder, n) in hidden]

    shutil.copytree(src, dest / "labkit", ignore=ignore)
    for p in [dest, *dest.rglob("*")]:
        p.chmod(0o755 if p.is_dir() else 0o644)
    return dest
#: Environment variables a grading kernel may see (beyond those the grader sets).
_PASS_ENV = ("MENAGERIE_ROOT", "LABKIT_SO_ARM100_ROOT", "OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE",
             "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def configure(c) -> None:
    """Put the trusted, sandboxed execution into an nbgrader config object ``c``."""
    from nbgrader.preprocessors import (AssignLatePenalties, CheckCellMetadata, IgnorePattern,
                                        LimitOutput, SaveAutoGrades)
    from nbconvert.preprocessors import ClearMetadataPreprocessor

    c.Autograde.autograde_preprocessors = [TrustedExecute, IgnorePattern, ClearMetadataPreprocessor,
                                           LimitOutput, SaveAutoGrades, AssignLatePenalties,
                                           CheckCellMetadata]


def sandbox_mode() -> str:
    """``"bubblewrap"`` (default) or ``"none"`` (``$LABKIT_GRADING_SANDBOX``)."""
    mode = os.environ.get(SANDBOX_ENV, "bubblewrap").strip().lower() or "bubblewrap"
    if mode not in ("bubblewrap", "none"):
        raise ValueError(f"{SANDBOX_ENV}={mode!r}: expected 'bubblewrap' or 'none'")
    return mode


class SandboxedKernelManager(AsyncKernelManager):
    """A kernel manager whose kernel process runs in a :class:`~labkit.grading.sandbox.Sandbox`.

    The kernel talks to nbgrader over Unix sockets in ``scratch/runtime`` (the sandbox has
    no network, not even loopback). ``grading_env`` is the kernel's whole environment.
    """

    def __init__(self, *args, scratch: str, sandbox: _sandbox.Sandbox | None, grading_env: dict, **kw):
        runtime = os.path.join(scratch, "runtime")
        kw.setdefault("transport", "ipc")
        kw.setdefault("connection_file", os.path.join(runtime, "kernel.json"))
        super().__init__(*args, **kw)
        self._sandbox, self._grading_env = sandbox, grading_env
        # A signal would reach bubblewrap, not the kernel inside it: interrupt by message
        # (ipykernel then interrupts itself), so a cell that never ends is stopped.
        self.kernel_spec.interrupt_mode = "message"

    def format_kernel_cmd(self, extra_arguments=None):
        # Quiet: without a parent pid (the sandbox hides it) ipykernel would print its
        # connection banner on the grader's terminal.
        cmd = super().format_kernel_cmd(extra_arguments) + ["--IPKernelApp.log_level=CRITICAL"]
        if os.path.exists(self.connection_file):
            os.chmod(self.connection_file, 0o644)  # the kernel runs as another user
        if self._sandbox is None:  # unprotected: same kernel, the grader's variables added
            return ["env", "-u", SECRET_ENV, *(f"{k}={v}" for k, v in self._grading_env.items()), *cmd]
        cwd = (self._launch_args or {}).get("cwd")
        sb = _sandbox.Sandbox(self._sandbox.bwrap, readable=self._sandbox.readable + ((cwd,) if cwd else ()),
                              writable=self._sandbox.writable, hidden=self._sandbox.hidden,
                              env=tuple(self._grading_env.items()), limits=self._sandbox.limits)
        return sb.wrap(cmd, cwd=cwd)


class TrustedExecute(Execute):
    """nbgrader's ``Execute``, with the kernel sandboxed and the test cells judged outside it."""

    memory_mb = Integer(4096, help="Address-space limit of the grading kernel's processes (MiB).").tag(config=True)
    cpu_seconds = Integer(300, help="CPU-time limit of each grading kernel process (s).").tag(config=True)
    processes = Integer(256, help="Process limit of the sandbox user (enforced when grading as root).").tag(config=True)
    file_mb = Integer(64, help="Largest file the submission may write (MiB).").tag(config=True)
    max_output_kb = Integer(1024, help="Output a notebook may produce in all (KiB); the rest is dropped.").tag(config=True)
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
        scratch = tempfile.mkdtemp(prefix="labkit-grade-")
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
                    limits=_sandbox.Limits(memory_mb=self.memory_mb, cpu_seconds=self.cpu_seconds,
                                           processes=self.processes, file_mb=self.file_mb))
            self._grading = dict(scratch=scratch, sandbox=sb, grading_env=env)
            self._output_budget = self.max_output_kb * 1024
            self._output_cut = False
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
            self._write_report(resources, info, report)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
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

    def create_kernel_manager(self):
        kn = self.kernel_name or self.nb.metadata.get("kernelspec", {}).get("name") or "python3"
        self.kernel_name = kn
        self.km = SandboxedKernelManager(kernel_name=kn, config=self.config, **self._grading)
        return self.km

    def output(self, outs, msg, display_id, cell_index):
        """Keep at most ``max_output_kb`` of output per notebook: a print loop cannot swell
        the grader's memory or the autograded notebook."""
        content = msg.get("content", {})
        size = len(json.dumps(content.get("data") or content.get("text") or content.get("traceback") or ""))
        if msg.get("msg_type") in ("stream", "display_data", "execute_result", "error", "update_display_data"):
            self._output_budget -= size
            if self._output_budget < 0 and msg.get("msg_type") != "error":
                if not self._output_cut:
                    self._output_cut = True
                    outs.append(new_output_text(f"[output cut: more than {self.max_output_kb} KiB]\n"))
                return None
        return super().output(outs, msg, display_id, cell_index)


def _fingerprint(plan) -> str:
    """A short digest of a submission's hidden configurations, for the instructor's report:
    tells draws apart without showing them."""
    hidden = {gid: [[a.tolist() for a in c.args] for p in plan.cells[gid] for c in p.cases]
              for gid in sorted(plan.hidden_cells)}
    return hashlib.sha256(json.dumps(hidden).encode()).hexdigest()[:16]


def new_output_text(text: str):
    return new_output("stream", name="stdout", text=text)


def _error_output(ename: str, message: str):
    return new_output("error", ename=ename, evalue=message, traceback=[f"\x1b[0;31m{ename}\x1b[0m: {message}"])
