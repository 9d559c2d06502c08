"""How a self-check speaks (one printed line, never an exception), and labkit's stand-in
for an exercise that is not written yet.

The checks of :mod:`labkit.practice` print through these helpers: :func:`not_yet_written`
while the student's function still raises ``NotImplementedError``, :func:`not_right_yet`
with what is wrong. :func:`or_labkit` lets the cells after an exercise run on labkit's own
function meanwhile.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["NOT_YET", "or_labkit", "function_name", "not_yet_written", "not_right_yet", "returned_array",
           "is_function", "is_blank", "vec"]

#: What a self-check prints (after the function's name) while the exercise is blank.
NOT_YET = "not yet written"


def function_name(fn) -> str:
    """The name a message calls ``fn`` by (``"your function"`` for a lambda or a nameless callable)."""
    name = getattr(fn, "__name__", None) or "your function"
    return "your function" if name == "<lambda>" else name


def not_yet_written(name: str) -> None:
    """Print that the exercise ``name`` is still blank, and what to do about it."""
    print(f"{name}: {NOT_YET}. Replace `raise NotImplementedError()` in its cell with your code, "
          "run that cell, then this self-check again.")


def not_right_yet(message: str) -> None:
    """Print ``message``, led by "Not right yet." unless it says so already."""
    text = message.strip()
    print(text if "not right yet" in text[:80] else "Not right yet. " + text)


def returned_array(got, name: str, what: str, where: str, forgot: str, dtype=None):
    """``got`` as an array, or None after saying what is wrong with it (None, not numbers).
    ``where``: e.g. " (config a)"; ``forgot``: the line the student may have left out."""
    if got is None:
        not_right_yet(f"{name} returned None{where}. Did you forget {forgot}?")
        return None
    try:
        return np.asarray(got, dtype=dtype)
    except (TypeError, ValueError):
        not_right_yet(f"{name} should return {what}, got a {type(got).__name__}{where}.")
        return None


def is_function(fn, what: str = "your function") -> bool:
    """True when ``fn`` is callable; otherwise False, after saying to pass ``what`` itself."""
    if callable(fn):
        return True
    not_right_yet(f"pass {what} itself (the name, without parentheses); got a {type(fn).__name__}.")
    return False


def is_blank(fn, *args) -> bool:
    """True (and the "not yet written" line printed) when ``fn(*args)`` raises NotImplementedError."""
    try:
        with np.errstate(all="ignore"):
            fn(*args)
    except NotImplementedError:
        not_yet_written(function_name(fn))
        return True
    except Exception:  # noqa: BLE001 - reported by the check itself, with the case
        return False
    return False


#: What :func:`attempt` returns when the call did not give a value.
FAILED = object()


def attempt(fn, name: str, *args):
    """``fn(*args)``, or :data:`FAILED` after saying why: still blank (NotImplementedError),
    or the exception it raised, by class and message."""
    try:
        return fn(*args)
    except NotImplementedError:
        not_yet_written(name)
    except Exception as exc:  # noqa: BLE001 - any error of the student's code is feedback
        not_right_yet(f"{name} raised {type(exc).__name__}: {exc}")
    return FAILED


def vec(x) -> str:
    """A vector as the messages show it: 4 decimals, tiny entries as 0."""
    return np.array2string(np.asarray(x, dtype=float), precision=4, suppress_small=True, separator=", ")


# --------------------------------------------------------------------------- fallbacks

def or_labkit(fn, fallback, name: str | None = None):
    """``fn``, or ``fallback`` (labkit's function) while ``fn`` raises ``NotImplementedError``.

    The returned function calls ``fn(*args)``; if that raises ``NotImplementedError`` (a
    blank exercise), it prints one line, once, and returns ``fallback(*args)`` from then on.
    ``name`` names the fallback in that line (default: its ``__qualname__``). Other errors of
    ``fn`` are not hidden: they propagate.
    """
    if not callable(fn):
        raise TypeError(f"fn must be a function, got {type(fn).__name__}")
    if not callable(fallback):
        raise TypeError(f"fallback must be a function, got {type(fallback).__name__}")
    label = name or getattr(fallback, "__qualname__", None) or "labkit's version"
    state = {"blank": False}

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if not state["blank"]:
            try:
                return fn(*args, **kwargs)
            except NotImplementedError:
                state["blank"] = True
                print(f"{function_name(fn)} is {NOT_YET}: the cells below use {label} instead.")
        return fallback(*args, **kwargs)

    return wrapper
