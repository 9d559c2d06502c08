"""Grading on a Dask cluster: where a notebook's judging and kernel run happen, when not here.

``python3 lab.py autograde --scheduler tcp://HOST:8786`` (or Dask's own ``scheduler-address``
setting, ``DASK_SCHEDULER_ADDRESS``) sets :data:`SCHEDULER_ENV` for the grading workers of
this machine; :class:`~labkit.grading.nbgrader.trusted_execute.TrustedExecute` then sends
each submitted notebook to the cluster (:func:`submit`) instead of grading it itself: the
task carries the notebook, the files beside it, the instructor's notebook, the course's
grading secret and the settings, and returns the graded notebook and the report. nbgrader
runs on this machine as always, so the gradebook has one writer (SQLite). A worker needs
labkit (the same version), bubblewrap and the robot models, as a grading machine does; one
without bubblewrap fails its tasks saying so, and :func:`check_workers` finds that before
anyone is graded.
"""

from __future__ import annotations

import atexit
import os
import uuid

from labkit.grading import sandbox

__all__ = ["SCHEDULER_ENV", "scheduler_address", "submit", "check_workers", "cluster_threads", "close_clients"]

SCHEDULER_ENV = "LABKIT_DASK_SCHEDULER"
_CLIENTS: dict = {}


def scheduler_address() -> str | None:
    """The scheduler to grade on: ``$LABKIT_DASK_SCHEDULER``, else Dask's ``scheduler-address``
    setting (``DASK_SCHEDULER_ADDRESS`` or its config files) where Dask is installed, else None."""
    address = os.environ.get(SCHEDULER_ENV, "").strip()
    if address:
        return address
    if not os.environ.get("DASK_SCHEDULER_ADDRESS") and not _dask_config_files():
        return None
    try:
        import dask.config  # noqa: PLC0415 - optional: only a course that grades on a cluster has Dask
    except ImportError:
        return None
    return dask.config.get("scheduler-address", None) or None


def _dask_config_files() -> bool:
    root = os.environ.get("DASK_CONFIG") or os.path.join(os.path.expanduser("~"), ".config", "dask")
    return os.path.isdir(root) and any(n.endswith((".yaml", ".yml")) for n in os.listdir(root))


def _client(address: str):
    # One client per process: a forked grading worker must not use its parent's (that client's
    # event-loop thread did not come along, and a submit would wait for ever).
    address_key = (os.getpid(), address)
    if address_key not in _CLIENTS:
        try:
            from distributed import Client  # noqa: PLC0415 - optional: the cluster extra
        except ImportError:
            raise RuntimeError("grading on a Dask cluster needs dask.distributed: pip install 'labkit[cluster]' "
                               "(or pip install distributed)") from None
        try:
            _CLIENTS[address_key] = Client(address, timeout=30, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise RuntimeError(f"cannot reach the Dask scheduler at {address} ({exc}); start one with "
                               "`dask scheduler` (see docs/instructors.md)") from None
    return _CLIENTS[address_key]


def submit(address: str, fn, job: dict, timeout: float) -> dict:
    """Run ``fn(job)`` on the cluster at ``address``; its result, or TimeoutError after
    ``timeout`` seconds (the task is then cancelled)."""
    client = _client(address)
    future = client.submit(fn, job, pure=False, key=f"labkit-grade-{uuid.uuid4().hex}")
    try:
        return future.result(timeout=timeout)
    except TimeoutError:
        future.cancel()
        raise


def _worker_report() -> dict:
    """On a worker: whether it can grade (bubblewrap), and its address."""
    from distributed import get_worker  # noqa: PLC0415 - optional: runs on a Dask worker

    return {"worker": get_worker().address, "sandbox": sandbox.find() is not None,
            "why": "" if sandbox.find() else sandbox.why_not()}


def check_workers(address: str, need_sandbox: bool = True) -> list[str]:
    """Problems of the cluster's workers, one line each (none: every worker can grade)."""
    client = _client(address)
    workers = list(client.scheduler_info().get("workers", {}))
    if not workers:
        return [f"the Dask scheduler at {address} has no workers: start some with `dask worker {address}`"]
    out = []
    for w in workers:
        info = client.submit(_worker_report, workers=[w], pure=False, allow_other_workers=False).result(timeout=60)
        if need_sandbox and not info["sandbox"]:
            out.append(f"worker {info['worker']} cannot grade in a sandbox: {info['why']}")
    return out


def cluster_threads(address: str) -> int:
    """How many tasks the cluster runs at once (its workers' threads)."""
    return max(1, sum(_client(address).nthreads().values()))


def close_clients() -> None:
    """Close this process's connections to clusters (at the end of a run, and at exit)."""
    for key in [k for k in _CLIENTS if k[0] == os.getpid()]:
        client = _CLIENTS.pop(key)
        try:
            client.close(timeout=10)
        except Exception:  # noqa: BLE001 - a cluster already gone: nothing to close
            pass


atexit.register(close_clients)
