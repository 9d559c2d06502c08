"""Call a function on a list of arguments in a forked child, under time limits.

Knows nothing about robots: :func:`run_calls` runs ``fn(*args)`` for each argument
tuple in a child process (Linux ``fork``; a thread elsewhere), with a time limit per
call and for all calls together, captures what the function prints or warns, and
describes each result as plain data (:class:`Call`, :class:`Returned`: defined in
:mod:`labkit.grading.results`, importable from here too). Those descriptions travel as
JSON only (:meth:`Call.to_json` / :meth:`Call.from_json`): numbers, strings and lists,
never objects or pickles, so the process that judges them never runs anything the
function made.

While the function runs, the child also records every call it makes *from its own
code* into the modules named in ``watch`` (e.g. ``labkit.chain``): how a rule such as
"do not call the ready-made forward kinematics" is checked at run time.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
import warnings
from collections.abc import Callable, Sequence

import numpy as np

from labkit.grading.results import MAX_RESULT_SIZE, Call, CallStatus, Returned, ResultKind, describe

__all__ = ["ResultKind", "CallStatus", "Returned", "Call", "run_calls", "MAX_RESULT_SIZE"]

_HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # labkit/


# =========================================================================== running

def _own_frames(tb) -> list[str]:
    """Traceback lines of the function's own code: labkit's frames are left out."""
    lines = []
    for fr in traceback.extract_tb(tb):
        if os.path.abspath(fr.filename).startswith(_HERE):
            continue
        src = (fr.line or "").strip()
        where = "your cell" if "ipykernel" in fr.filename or fr.filename.startswith("<") else fr.filename
        lines.append(f"line {fr.lineno} of {where}, in {fr.name}" + (f": {src}" if src else ""))
    return lines[-4:]


#: Audit events that start another process: its calls would be out of the watcher's sight.
_PROCESS_EVENTS = {"os.fork", "os.forkpty", "os.posix_spawn", "os.spawn", "os.exec", "os.system",
                   "subprocess.Popen", "pty.spawn"}


def _module_path(name: str) -> str | None:
    """Where module ``name`` is installed (its file, or its folder for a package), or None."""
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.origin or spec.origin in ("built-in", "frozen"):
        return None
    origin = os.path.realpath(spec.origin)
    return os.path.dirname(origin) if os.path.basename(origin) == "__init__.py" else origin


class _Watcher:
    """A profile hook that notes calls from outside the watched modules into them.

    Modules are known by where they are installed, not only by their names: labkit's own
    internals are the code under labkit's folder (a module of the student's called
    ``labkit_helper`` is not), and a watched module's code counts however it was imported.
    Set in the calling thread and in every thread it starts; starting another process
    (whose calls it could not see) is noted too, through an audit hook.
    """

    def __init__(self, watch: Sequence[str]):
        self.prefixes = tuple(watch)
        self.paths = tuple(p for p in (_module_path(m) for m in watch) if p)
        self.seen: set[str] = set()
        self.active = False

    def _watched(self, module: str, filename: str) -> bool:
        if any(module == p or module.startswith(p + ".") for p in self.prefixes):
            return True
        return bool(filename) and any(filename == p or filename.startswith(p + os.sep) for p in self.paths)

    def __call__(self, frame, event, arg):
        if event != "call":
            return
        code = frame.f_code
        filename = os.path.realpath(code.co_filename) if code.co_filename[:1] not in ("<", "") else ""
        module = frame.f_globals.get("__name__", "") or ""
        if not self._watched(module, filename):
            return
        caller = frame.f_back
        if caller is not None:
            cfile = caller.f_code.co_filename
            cfile = os.path.realpath(cfile) if cfile[:1] not in ("<", "") else ""
            cmod = caller.f_globals.get("__name__", "") or ""
            if (cfile and cfile.startswith(_HERE + os.sep)) or self._watched(cmod, cfile):
                return  # labkit's own internals calling each other
        self.seen.add(f"{module}.{getattr(code, 'co_qualname', code.co_name)}")

    def audit(self, event: str, args) -> None:
        if self.active and event in _PROCESS_EVENTS:
            self.seen.add(f"a new process ({event})")

    def start(self) -> None:
        self.active = True
        threading.setprofile(self)
        sys.setprofile(self)

    def stop(self) -> None:
        sys.setprofile(None)
        threading.setprofile(None)
        self.active = False


def _one_call(fn, args: tuple, watcher: "_Watcher | None") -> Call:
    out = io.StringIO()
    if watcher:
        watcher.seen = set()
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught, \
            contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        warnings.simplefilter("always")
        if watcher:
            watcher.start()
        try:
            value = fn(*[np.array(a, dtype=float) if isinstance(a, np.ndarray) else a for a in args])
        except BaseException as exc:  # SystemExit and KeyboardInterrupt too: report, never leak
            if watcher:
                watcher.stop()
            call = Call(CallStatus.RAISED, exc_type=type(exc).__name__, exc_message=_safe_str(exc)[:500],
                        exc_where=_own_frames(exc.__traceback__))
        else:
            if watcher:
                watcher.stop()
            try:
                call = Call(CallStatus.OK, returned=describe(value))
            except BaseException as exc:  # a result whose methods raise
                call = Call(CallStatus.OK, returned=Returned(ResultKind.OTHER, "?", detail=f"could not be read ({exc!r})"))
    call.seconds = time.perf_counter() - start
    call.stdout = out.getvalue()[-4000:]
    call.warnings = [f"{w.category.__name__}: {w.message}" for w in caught[:10]]
    call.watched = sorted(watcher.seen) if watcher else []
    return call


def _safe_str(exc: BaseException) -> str:
    try:
        return str(exc)
    except Exception:
        return f"<{type(exc).__name__}>"


def _child(fn, arg_list, conn, budget: float, watch, hide=()) -> None:
    """In the forked child: run the calls, send each result as JSON, never return."""
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.alarm(int(budget) + 10)  # an orphaned endless loop must not keep a core busy
    with contextlib.suppress(Exception):
        # optional: some Python builds lack _ctypes; the child then just outlives a killed parent
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG: die with the parent
    # Output written straight to the file descriptors (C libraries) would reach a notebook
    # through the kernel's capture of fd 1/2 and count as stderr: discard it.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    sys.stdout = sys.stderr = io.StringIO()
    _hide(fn, hide)
    watcher = _Watcher(watch) if watch else None
    if watcher:
        sys.addaudithook(watcher.audit)  # for good: this process only runs the calls
    for args in arg_list:
        call = _one_call(fn, args, watcher)
        conn.send_bytes(json.dumps(call.to_json()).encode())
    conn.close()


def _hide(fn, names: Sequence[str]) -> None:
    """Remove ``names`` from the module namespace ``fn`` runs in (in this process only)."""
    ns = getattr(fn, "__globals__", None)
    if isinstance(ns, dict):
        for name in names:
            ns.pop(name, None)


def _run_forked(fn, arg_list, timeout: float, budget: float, watch, hide=()) -> list[Call]:
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    with warnings.catch_warnings():
        # Python 3.12+ warns that fork() in a multi-threaded process (a kernel) may deadlock;
        # the child only runs the function and writes to a pipe.
        warnings.simplefilter("ignore")
        proc = ctx.Process(target=_child, args=(fn, arg_list, child, budget, watch, tuple(hide)),
                           daemon=True)
        proc.start()
    child.close()
    calls: list[Call] = []
    start = last = time.monotonic()
    reason = ""
    try:
        while len(calls) < len(arg_list):
            now = time.monotonic()
            wait = min(last + timeout, start + budget) - now
            if wait <= 0:
                reason = "budget" if now >= start + budget else "call"
                break
            if not parent.poll(wait):
                continue
            try:
                data = parent.recv_bytes(1 << 22)
            except (EOFError, OSError):
                reason = "eof"
                break
            calls.append(Call.from_json(json.loads(data)))
            last = time.monotonic()
    finally:
        if len(calls) < len(arg_list) and proc.is_alive():
            proc.kill()
        proc.join(5)
        parent.close()
    if len(calls) < len(arg_list):
        elapsed = time.monotonic() - last
        if reason == "eof":
            calls.append(Call(CallStatus.CRASHED, exc_message=_exit_text(proc.exitcode), seconds=elapsed))
        else:
            calls.append(Call(CallStatus.TIMEOUT, exc_message=reason, seconds=elapsed))
        calls += [Call(CallStatus.SKIPPED) for _ in range(len(arg_list) - len(calls))]
    return calls


def _exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"the Python process running it was killed by {name}"
    if code is None:
        return "the Python process running it stopped"
    return f"the Python process running it exited with code {code} (os._exit?)"


def _run_threaded(fn, arg_list, timeout: float, budget: float, watch) -> list[Call]:
    """Fallback without fork (Windows, macOS): a daemon thread per call, abandoned on timeout."""
    calls: list[Call] = []
    start = time.monotonic()
    for args in arg_list:
        box: list[Call] = []
        t = threading.Thread(target=lambda a=args: box.append(_one_call(fn, a, _Watcher(watch) if watch else None)),
                             daemon=True)
        t.start()
        t.join(max(0.0, min(timeout, start + budget - time.monotonic())))
        if not box:
            calls.append(Call(CallStatus.TIMEOUT, seconds=timeout, exc_message="call"))
            break
        calls.append(box[0])
    calls += [Call(CallStatus.SKIPPED) for _ in range(len(arg_list) - len(calls))]
    return calls


def run_calls(fn: Callable, arg_list: Sequence[tuple], timeout: float = 5.0, budget: float = 15.0,
              watch: Sequence[str] = ()) -> list[Call]:
    """Call ``fn(*args)`` for each tuple in ``arg_list``, isolated, with time limits.

    ``timeout``: seconds per call; ``budget``: seconds for all calls; after a timeout the
    remaining calls are ``"skipped"``. Array arguments are copied for every call.
    ``watch``: module names whose functions the calls must not use (see :class:`Call`).
    Nothing ``fn`` prints or warns leaves this function; one :class:`Call` per tuple.
    """
    if not callable(fn):
        raise TypeError(f"fn must be callable, got {type(fn).__name__}")
    if not (timeout > 0 and budget > 0):
        raise ValueError(f"timeout and budget must be positive, got {timeout!r}, {budget!r}")
    arg_list = [tuple(np.array(a, dtype=float) if isinstance(a, (np.ndarray, list)) else a for a in args)
                for args in arg_list]
    forked = sys.platform.startswith("linux") and hasattr(os, "fork")
    runner = _run_forked if forked else _run_threaded
    return runner(fn, arg_list, float(timeout), float(budget), tuple(watch))
