"""Where the lab code is running: a student's notebook, CI, or the autograder.

``LABKIT_MODE`` selects it:

``student`` (default)
    everything on: progress bars, full-size renders, videos shown inline.
``ci``
    notebooks re-run by continuous integration: renders are real (callers choose small
    sizes), progress bars are off so logs stay readable.
``grading``
    nbgrader's autograder: render functions return tiny black frames without creating
    an OpenGL context, and ``show_*`` display nothing, so a graded notebook never spends
    time (or needs a GPU/EGL) on pictures that no test looks at.
"""

from __future__ import annotations

import enum
import os
import sys

__all__ = ["Mode", "MODES", "run_mode", "interactive", "in_notebook", "frontend_shows_widgets"]


class Mode(enum.StrEnum):
    """The run modes. A member equals its value (``Mode.CI == "ci"``) and prints as it."""

    STUDENT = "student"
    CI = "ci"
    GRADING = "grading"


#: The values ``LABKIT_MODE`` accepts, in the order the docs list them.
MODES = tuple(m.value for m in Mode)


def run_mode() -> Mode:
    """``LABKIT_MODE`` (case-insensitive, surrounding blanks ignored), :attr:`Mode.STUDENT` if unset.

    Raises ValueError for any other value, so a typo such as ``LABKIT_MODE=grade`` fails
    loudly instead of silently rendering full-size videos in the autograder. Unset, a
    kernel that nbgrader itself runs for autograding (``NBGRADER_EXECUTION=autograde``)
    counts as ``grading``, so plain ``nbgrader autograde`` gets the same behaviour.
    """
    raw = os.environ.get("LABKIT_MODE")
    default = Mode.GRADING if os.environ.get("NBGRADER_EXECUTION") == "autograde" else Mode.STUDENT
    value = (raw or "").strip().lower() or default
    try:
        return Mode(value)
    except ValueError:
        raise ValueError(f"LABKIT_MODE={raw!r} is not a known mode; expected one of "
                         f"{', '.join(MODES)} (or unset for student)") from None


def interactive() -> bool:
    """True when a notebook should show live widgets (sliders): student mode, in a kernel
    whose frontend can show them.

    CI and the autograder (``ci``/``grading`` modes), plain Python scripts and notebooks
    executed headless (nbclient, ``jupyter nbconvert --execute``, papermill, nbval) get
    False, so a cell can write ``if mode.interactive(): ...`` and print a note otherwise.
    See :func:`frontend_shows_widgets` for why headless runs must not create widgets.
    """
    return run_mode() is Mode.STUDENT and in_notebook() and frontend_shows_widgets()


def frontend_shows_widgets() -> bool:
    """True when the cell being run was sent by a frontend that can display widgets.

    The Jupyter protocol has no "I can render widgets" flag, but every interactive
    frontend (JupyterLab, Notebook, VS Code, Colab) executes cells with
    ``allow_stdin=True`` so that ``input()`` works, while headless executors (nbclient
    and everything built on it, nbval) send ``allow_stdin=False``. That flag of the
    current execute request is the test.

    Headless executors must not get widgets: nbclient imitates an Output widget by
    sending comm messages on the shell socket while it waits on that socket for the
    cell's reply, and when that race is lost the reply is never seen and the cell hangs
    until the timeout, or forever without one (jupyter/nbclient#312). Nobody could move
    the sliders there anyway.
    """
    kernel = _kernel()
    if kernel is None:
        return False
    parent = None
    get_parent = getattr(kernel, "get_parent", None)
    if callable(get_parent):
        try:
            parent = get_parent("shell")
        except Exception:  # pragma: no cover - an ipykernel without channel names
            parent = None
    content = (parent or {}).get("content") or {}
    if "allow_stdin" in content:
        return bool(content["allow_stdin"])
    # Older kernels keep the flag of the running request on the kernel object.
    return bool(getattr(kernel, "_allow_stdin", False))


def _kernel():
    """The running ipykernel kernel object, or None outside a kernel."""
    if "IPython" not in sys.modules:  # no kernel without IPython already loaded
        return None
    try:
        from IPython import get_ipython  # optional: IPython comes with a kernel; loaded already here
    except ImportError:  # pragma: no cover - IPython half-installed
        return None
    shell = get_ipython()
    return getattr(shell, "kernel", None) if shell is not None else None


def in_notebook() -> bool:
    """True inside a Jupyter/Colab kernel, where rich output (HTML video) can be displayed.

    Also True for notebooks executed headless: their outputs (images, videos) are kept.
    """
    return _kernel() is not None
