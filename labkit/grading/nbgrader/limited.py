"""nbgrader's ``Execute`` in a sandboxed kernel, within limits for the whole notebook.

:class:`LimitedExecute`: memory and processes of the whole sandbox (a cgroup), per-process
limits, a time limit per cell and one for the notebook, and a cap on all the notebook's
outputs; :meth:`LimitedExecute.limits_report` says what held and what was hit.
"""

from __future__ import annotations

import json
import math
import threading
import time

from nbclient.exceptions import CellTimeoutError, DeadKernelError
from nbformat.v4 import new_output
from nbgrader.preprocessors import Execute
from traitlets import Bool, Integer

from labkit.grading import sandbox as _sandbox
from labkit.grading.nbgrader.kernel import SandboxedKernelManager

__all__ = ["LimitedExecute"]


class LimitedExecute(Execute):
    """nbgrader's ``Execute`` in a sandboxed kernel, with limits that hold for the whole notebook.

    * Memory (``sandbox_memory_mb``) and process count (``processes``) of the whole sandbox,
      all its processes together, in a cgroup (:class:`~labkit.grading.sandbox.Cgroup`); past
      the memory limit the kernel's OOM killer ends a process of the sandbox (often the
      kernel: the cells after it are then not run). Where no cgroup can be made, only the
      per-process limits hold, with a warning (or a refusal: ``require_sandbox_limits``).
    * Per process: address space (``memory_mb``: an allocation past it raises
      ``MemoryError``), CPU time (``cpu_seconds``), file size (``file_mb``).
    * In-memory ``/tmp``, home and ``/dev/shm`` of ``tmp_mb`` each; the folder shared with
      the grader (the kernel's connection files) is a tmpfs of
      ``scratch_mb`` as root, else counted in the memory limit.
    * Time: ``timeout`` per cell (nbgrader's) and ``notebook_timeout`` for all the cells
      together; a cell is stopped when either runs out, the cells after the notebook's time
      is used up are not run (each gets a note saying so), and a kernel that ignores the
      interrupt is ended ``kill_grace`` seconds later.
    * Output: ``max_output_kb`` for all outputs of the notebook together, of every kind
      (streams, displays, results, errors and their tracebacks, widget messages). Past it
      outputs are dropped, an error is kept as its name and a shortened message only.

    :meth:`limits_report` says what held and what was hit, for the grading report.
    """

    memory_mb = Integer(4096, help="Address-space limit of each grading kernel process (MiB).").tag(config=True)
    sandbox_memory_mb = Integer(2048, help="Memory limit of a notebook's whole sandbox, all its processes and "
                                "in-memory files together (MiB; needs a cgroup).").tag(config=True)
    cpu_seconds = Integer(300, help="CPU-time limit of each grading kernel process (s).").tag(config=True)
    processes = Integer(256, help="Processes and threads of a notebook's whole sandbox (needs a cgroup; "
                        "without one, as root, the sandbox user's RLIMIT_NPROC).").tag(config=True)
    file_mb = Integer(64, help="Largest file the submission may write (MiB).").tag(config=True)
    tmp_mb = Integer(256, help="Size of each of the sandbox's in-memory /tmp, home and /dev/shm (MiB).").tag(config=True)
    scratch_mb = Integer(64, help="Size of the folder shared by the grader and the sandbox (MiB; a tmpfs "
                         "of its own when grading as root, else bounded by sandbox_memory_mb).").tag(config=True)
    max_output_kb = Integer(1024, help="Output a notebook may produce in all, tracebacks included (KiB); "
                            "the rest is dropped.").tag(config=True)
    notebook_timeout = Integer(120, help="Time for all the cells of one notebook together (s); the cells "
                               "after it are not run. 0: no limit beyond the per-cell timeout.").tag(config=True)
    kill_grace = Integer(10, help="Seconds after notebook_timeout before a kernel that ignores the interrupt "
                         "is ended.").tag(config=True)
    require_sandbox_limits = Bool(False, help="Refuse to grade where the memory and process limits cannot "
                                  "hold for the whole sandbox (no cgroup), instead of warning.").tag(config=True)

    # ---------------------------------------------------------------- set-up

    def sandbox_limits(self) -> _sandbox.Limits:
        """The :class:`~labkit.grading.sandbox.Limits` these settings give."""
        return _sandbox.Limits(memory_mb=self.memory_mb, cpu_seconds=self.cpu_seconds, processes=self.processes,
                               file_mb=self.file_mb, tmp_mb=self.tmp_mb, sandbox_memory_mb=self.sandbox_memory_mb)

    def _make_scratch(self, sandboxed: bool = True) -> str:
        """A new scratch folder for one notebook (see :func:`~labkit.grading.sandbox.make_scratch`).

        With ``sandboxed`` and ``require_sandbox_limits``, refuses (RuntimeError, saying what to
        set up) where no cgroup can be made, before anything runs.
        """
        if sandboxed:
            self._whole_limits()
        in_memory = _sandbox.cgroups.cgroup_support()[0] is not None
        self._scratch = _sandbox.make_scratch(self.scratch_mb, in_memory=in_memory)
        return self._scratch.path

    def _remove_scratch(self) -> None:
        scratch, self._scratch = getattr(self, "_scratch", None), None
        if scratch is not None:
            scratch.close()

    def use_sandbox(self, scratch: str, sandbox: _sandbox.Sandbox | None, grading_env: dict) -> None:
        """Run the next :meth:`preprocess` in ``sandbox`` (None: unprotected) with connection
        files in ``scratch/runtime`` and ``grading_env`` as the kernel's environment."""
        self._grading = dict(scratch=scratch, sandbox=sandbox, grading_env=grading_env)

    def _whole_limits(self) -> str | None:
        """The cgroup kind that will hold the sandbox, or None (then warns, or refuses)."""
        kind, why = _sandbox.cgroups.cgroup_support()
        if kind is None and self.require_sandbox_limits:
            raise RuntimeError(_sandbox.limits_warning() + " (c.TrustedExecute.require_sandbox_limits is set, "
                               "so nothing was graded)")
        return kind

    def preprocess(self, nb, resources=None, km=None):
        """Execute ``nb`` (see :meth:`use_sandbox`) within the limits; :meth:`limits_report` then says how."""
        grading = getattr(self, "_grading", None)
        if grading is None:
            raise RuntimeError("LimitedExecute.preprocess needs use_sandbox(...) first")
        self._output_budget, self._output_cut = self.max_output_kb * 1024, False
        self._deadline = self._t0 = self._timer = None
        self._killed, self._skipped, self._started = None, [], set()
        self._cgroup = self._warning = None
        self._cgroup_stats: dict = {}
        if grading["sandbox"] is not None:
            if self._whole_limits() is not None:
                self._cgroup = _sandbox.Cgroup.create(grading["sandbox"].limits)
            else:
                self._warning = _sandbox.limits_warning()
                self.log.warning("%s", self._warning)
        grading["cgroup"] = self._cgroup
        try:
            return super().preprocess(nb, resources, km=km)
        finally:
            self._t_end = time.monotonic()
            if self._timer is not None:
                self._timer.cancel()
            self._not_run = self._cells_not_run(nb)
            if self._cgroup is not None:
                self._cgroup_stats = self._cgroup.stats()
                self._cgroup.close()

    def create_kernel_manager(self):
        # Ended, not asked to shut down: the kernel is the student's (it may ignore the request, or
        # have broken the sockets it would come on), and its sandbox goes with it anyway.
        self.shutdown_kernel = "immediate"
        kn = self.kernel_name or self.nb.metadata.get("kernelspec", {}).get("name") or "python3"
        self.kernel_name = kn
        # A message far past the whole notebook's output budget could never be kept: ZMQ drops
        # it before the grader reads a byte of it (8 MiB more leave room for an error reply,
        # whose traceback is cut only once it has arrived).
        self.km = SandboxedKernelManager(kernel_name=kn, config=self.config,
                                         max_message_bytes=4 * self.max_output_kb * 1024 + (8 << 20), **self._grading)
        return self.km

    # ---------------------------------------------------------------- time

    def preprocess_cell(self, cell, resources, index):
        """Run the cell unless the notebook's time is used up (then it gets a note instead)."""
        if cell.get("cell_type") != "code" or not cell.get("source", "").strip():
            return super().preprocess_cell(cell, resources, index)
        now = time.monotonic()
        if self._deadline is None:
            self._start_clock(now)
        elif self._deadline is not False and now >= self._deadline:
            self._skipped.append(index)
            cell.outputs = [new_output("stream", name="stderr", text=(
                f"[not run: the notebook's time limit of {self.notebook_timeout} s was used up]\n"))]
            cell.execution_count = None
            return cell, self.resources
        self._started.add(index)
        try:
            return super().preprocess_cell(cell, resources, index)
        except CellTimeoutError:
            # nbclient gives up on a cell that goes on after being interrupted at its timeout:
            # the kernel is stuck in it, so no later cell could run. End it: what ran counts.
            self._kill_kernel("stuck")
            raise DeadKernelError(f"cell {index} did not stop when interrupted at its time limit") from None

    def _start_clock(self, now: float) -> None:
        self._t0 = now
        if self._cgroup is not None and self.km is not None and getattr(self.km.provisioner, "pid", None):
            self._cgroup.locate(self.km.provisioner.pid)
        if self.notebook_timeout <= 0:
            self._deadline = False
            return
        self._deadline = now + self.notebook_timeout
        self._timer = threading.Timer(self.notebook_timeout + self.kill_grace, self._time_over)
        self._timer.daemon = True
        self._timer.start()

    def _get_timeout(self, cell):
        """The cell's timeout: nbgrader's per-cell one, shortened to what the notebook has left."""
        timeout = super()._get_timeout(cell)
        if self._deadline:
            left = max(1, math.ceil(self._deadline - time.monotonic()))
            timeout = left if timeout is None else min(timeout, left)
        return timeout

    def _time_over(self) -> None:
        """``kill_grace`` s after the notebook's time (timer thread): end a kernel still busy with
        a cell of the submission (one that ignored the interrupt at its timeout)."""
        self._kill_kernel("time")

    def _kill_kernel(self, why: str = "time") -> None:
        """End the kernel: still busy ``kill_grace`` s after the notebook's time (``why="time"``,
        from the timer thread) or stuck in a cell that ignores the interrupt (``"stuck"``)."""
        if self._killed:
            return
        self._killed = why
        self.log.warning("%s: ending the kernel", "the notebook's time limit is over and its kernel still runs"
                         if why == "time" else "a cell did not stop when interrupted at its time limit")
        if self._cgroup is not None:
            self._cgroup.kill()
        process = getattr(getattr(self.km, "provisioner", None), "process", None)
        if process is not None:
            try:
                process.kill()
            except OSError:
                pass

    def _cells_not_run(self, nb) -> dict:
        """The submission's code cells that did not run: how many, and the grade ids among them."""
        cells = [c for i, c in enumerate(nb.cells) if c.get("cell_type") == "code" and c.get("source", "").strip()
                 and i not in self._started]
        gids = [c.get("metadata", {}).get("nbgrader", {}).get("grade_id") for c in cells]
        return {"count": len(cells), "grade_ids": [g for g in gids if g]}

    # ---------------------------------------------------------------- output

    def _admit(self, msg: dict):
        """``msg`` if it fits in what is left of the output budget, else a shortened copy or None.

        Too big: a stream keeps the part that fits (the budget is then spent), an error keeps its
        name and the start of its message (no traceback), anything else is dropped; what is left
        of the budget stays for later outputs.
        """
        content = msg.get("content", {})
        size = len(json.dumps(content)) + sum(len(b) for b in msg.get("buffers") or ())
        if size <= self._output_budget:
            self._output_budget -= size
            return msg
        self._output_cut = True
        kind = msg.get("msg_type")
        if kind == "error":
            evalue = str(content.get("evalue", ""))
            short = {"ename": str(content.get("ename", "Error"))[:200],
                     "evalue": evalue[:2000] + (" [...]" if len(evalue) > 2000 else ""),
                     "traceback": [f"[traceback cut: the notebook's outputs reached {self.max_output_kb} KiB]"]}
            self._output_budget = max(0, self._output_budget - len(json.dumps(short)))
            return {**msg, "content": short}
        if kind == "stream" and self._output_budget > 0:
            text, self._output_budget = str(content.get("text", ""))[:self._output_budget], 0
            return {**msg, "content": {**content, "text": text}}
        return None

    def output(self, outs, msg, display_id, cell_index):
        """Keep at most ``max_output_kb`` of output per notebook, errors included: a print loop or a
        huge traceback cannot swell the grader's memory or the autograded notebook."""
        if msg.get("msg_type") not in ("stream", "display_data", "execute_result", "error"):
            return super().output(outs, msg, display_id, cell_index)
        admitted = self._admit(msg)
        if admitted is msg:
            return super().output(outs, msg, display_id, cell_index)
        out = None
        if admitted is not None and admitted["msg_type"] == "stream":  # the part that still fits
            out = super().output(outs, admitted, display_id, cell_index)
        elif admitted is not None and not any(o.get("output_type") == "error" for o in outs):
            out = super().output(outs, admitted, display_id, cell_index)  # one short error per cell
        if not any(o.get("output_type") == "stream" and "[output cut:" in o.get("text", "") for o in outs):
            outs.append(new_output("stream", name="stderr", text=f"\n[output cut: a notebook's outputs are "
                                   f"limited to {self.max_output_kb} KiB in all]\n"))
        return out

    def _update_display_id(self, display_id, msg):
        if self._admit(msg) is msg:
            super()._update_display_id(display_id, msg)

    def handle_comm_msg(self, outs, msg, cell_index):
        if self._admit(msg) is msg:
            super().handle_comm_msg(outs, msg, cell_index)

    def on_cell_executed(self, **kwargs):
        """nbgrader adds the execute reply's error when no output showed it: cap that one too."""
        cell = kwargs["cell"]
        before = len(cell.outputs)
        super().on_cell_executed(**kwargs)
        for k in range(before, len(cell.outputs)):
            out = cell.outputs[k]
            if out.get("output_type") == "error":
                admitted = self._admit({"msg_type": "error", "content": dict(out)})
                if admitted is not None and admitted["content"] is not out:
                    out.update(admitted["content"])

    # ---------------------------------------------------------------- report

    def limits_report(self) -> dict:
        """What held while the last notebook ran and what it hit, for the grading report."""
        lim = {"sandbox_memory_mb": self.sandbox_memory_mb, "processes": self.processes,
               "memory_mb_per_process": self.memory_mb, "cpu_seconds_per_process": self.cpu_seconds,
               "file_mb": self.file_mb, "tmp_mb": self.tmp_mb, "scratch_mb": self.scratch_mb,
               "cell_timeout_s": self.timeout, "notebook_timeout_s": self.notebook_timeout,
               "max_output_kb": self.max_output_kb}
        scratch = getattr(self, "_scratch", None)
        out = {"settings": lim, "whole_sandbox": self._cgroup.kind if getattr(self, "_cgroup", None) else None,
               "scratch": scratch.kind if scratch is not None else None,
               "seconds": round(self._t_end - self._t0, 1) if getattr(self, "_t0", None) else 0.0,
               "cells_not_run": getattr(self, "_not_run", {"count": 0, "grade_ids": []}),
               **getattr(self, "_cgroup_stats", {})}
        hit, notes = [], []
        if out.get("oom_kills"):
            hit.append("memory")
            notes.append(f"the submission reached its memory limit ({self.sandbox_memory_mb} MiB for all its "
                         f"processes): {out['oom_kills']} process(es) ended")
        if out.get("process_limit_hits"):
            hit.append("processes")
            notes.append(f"the submission tried to start more than {self.processes} processes")
        not_run = out["cells_not_run"]
        later = (f"{not_run['count']} cell(s) not run"
                 + (f" ({', '.join(not_run['grade_ids'])})" if not_run["grade_ids"] else ""))
        if self._skipped or self._killed == "time":
            hit.append("time")
            notes.append(f"the notebook's time limit of {self.notebook_timeout} s was used up: {later}")
        elif self._killed == "stuck":
            hit.append("time")
            notes.append(f"a cell went on after being interrupted at its time limit of {self.timeout} s, so its "
                         f"kernel was ended: {later}")
        if self._output_cut:
            hit.append("output")
            notes.append(f"outputs past {self.max_output_kb} KiB were dropped")
        if self._warning:
            notes.append(self._warning)
        out.update(hit=hit, notes=notes, warning=self._warning)
        return out

