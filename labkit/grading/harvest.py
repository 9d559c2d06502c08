"""Inside the sandboxed kernel of a grading run: call the graded functions, save the numbers.

The trusted grader adds one cell at the very end of the notebook it grades, after every
cell of the submission has run::

    __import__("labkit.grading.harvest", fromlist=["run"]).run('{"cells": ...}')

Its argument is the grader's plan as JSON (:meth:`labkit.grading.trusted.Plan.harvest_spec`):
which functions each test cell checks and the exact arguments, hidden configurations
included — so those reach the kernel only now, when nothing of the submission is left to
run but the graded functions themselves. :func:`run` first removes the course's own objects
from the notebook's namespace (a test cell's reference, the grading module: nothing a graded
function may lean on), then calls each function through
:func:`labkit.grading.runner.run_calls` (a forked child, time limits) and writes the plain
results as JSON to ``$LABKIT_GRADING_OUT/<grade id>.json``. It decides nothing: the grader
reads those files and judges. Whatever the submission did to this process, it can only
change which numbers are written, never how they are judged.
"""

from __future__ import annotations

import json
import os
import types

import numpy as np

from labkit.grading.checks import hung_before
from labkit.grading.results import Call, CallStatus
from labkit.grading.runner import run_calls

OUT_ENV = "LABKIT_GRADING_OUT"

__all__ = ["run", "OUT_ENV"]


def _course_object(value) -> bool:
    """Objects of the grading itself (a problem, a reference, the module), wherever bound."""
    if isinstance(value, types.ModuleType):
        return (value.__name__ or "").startswith("labkit.grading")
    module = getattr(type(value), "__module__", "") or ""
    return module.startswith("labkit.grading")


def run(spec_json: str) -> None:
    """Harvest the results of every planned check (``spec_json``: the grader's plan); prints nothing."""
    from IPython import get_ipython  # heavy (~0.2 s): loaded in the kernel this runs in, not for OUT_ENV

    spec = json.loads(spec_json)
    ns = get_ipython().user_ns
    for name in spec.get("hide", []):
        ns.pop(name, None)
    for name in [k for k, v in list(ns.items()) if _course_object(v)]:
        ns.pop(name, None)
    out_dir = os.environ[OUT_ENV]
    for grade_id, checks in spec["cells"].items():
        results = [_harvest(ns, chk) for chk in checks]
        out = os.path.join(out_dir, f"{grade_id}.json")
        tmp = out + ".part"
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump({"grade_id": grade_id, "checks": results}, fh)
        os.replace(tmp, out)


def _harvest(ns: dict, chk: dict) -> dict:
    fn = ns.get(chk["function"])
    if not callable(fn):
        return {"function": chk["function"], "missing": True, "calls": []}
    args = [tuple(np.array(a, dtype=float) for a in case) for case in chk["args"]]
    if hung_before(fn) is not None:  # it already hung in this kernel: do not wait for it again
        calls = [Call(CallStatus.TIMEOUT, exc_message="call")] + [Call(CallStatus.SKIPPED) for _ in args[1:]]
    else:
        calls = run_calls(fn, args, timeout=chk["timeout"], budget=chk["budget"], watch=chk["watch"])
    out = {"function": chk["function"], "missing": False, "calls": [c.to_json() for c in calls]}
    if "frame_var" in chk:  # the frame the student states: a short str, or nothing
        frame = ns.get(chk["frame_var"])
        if isinstance(frame, str):
            out["frame"] = frame[:200]
        elif frame is not None:
            out["frame_type"] = type(frame).__name__[:40]
    return out
