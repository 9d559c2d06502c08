"""Task 0's self-checks: the SO(3) logarithm, Rodrigues' formula and the SE(3) exponential.

Each check runs the student's function on cases chosen to reach every branch (the three
cases of the logarithm, half turns where ``1 + r33 = 0``, pitched and prismatic screws),
compares with :mod:`labkit.lie` and prints one line: correct, not yet written, or the first
case that fails with its likely cause. The worked solution of the logarithm exercise is not
here: it is the instructor's (:mod:`labkit.practice.solutions`).
"""

from __future__ import annotations

import numpy as np

from labkit.lie import exp_se3, exp_so3, log_so3, rot_x, rot_z
from labkit.practice.feedback import function_name, is_blank, is_function, not_right_yet, returned_array, vec

__all__ = ["check_log_so3", "check_rodrigues", "check_exp_se3"]


# --------------------------------------------------------------------------- the SO(3) log

def _log_cases():
    tilted = np.array([1.0, 2.0, 2.0]) / 3
    general = np.array([0.0, np.sqrt(3) / 2, 0.5])
    flat = np.array([0.6, 0.8, 0.0])
    return [
        ("case 1 (R = I, theta = 0)", 1, np.eye(3)),
        ("case 2 (theta = pi) about z", 2, rot_z(np.pi)),
        ("case 2 (theta = pi) about x, where 1 + r33 = 0", 2, rot_x(np.pi)),
        ("case 2 (theta = pi) about (0.6, 0.8, 0), where 1 + r33 = 0", 2, exp_so3(np.pi * flat)),
        ("case 2 (theta = pi) about (1, 2, 2)/3", 2, exp_so3(np.pi * tilted)),
        ("case 3, 30 deg about (0, sqrt(3)/2, 1/2)", 3, exp_so3(np.radians(30) * general)),
        ("case 3, 120 deg about (1, 2, 2)/3", 3, exp_so3(np.radians(120) * tilted)),
        ("case 3, 2.5 rad about -y", 3, exp_so3(2.5 * np.array([0.0, -1.0, 0.0]))),
    ]


def _log_hint(case: int, got: np.ndarray, expected: np.ndarray, R: np.ndarray) -> str:
    theta = np.linalg.norm(expected)
    if np.allclose(got, -expected, atol=1e-6) and case == 3:
        return "the sign is flipped: [omega_hat] = (R - R^T) / (2 sin theta), not (R^T - R)."
    if theta > 0 and (np.allclose(got, expected / theta, atol=1e-6)
                      or (case == 2 and np.allclose(got, -expected / theta, atol=1e-6))):
        return "you returned the unit axis omega_hat; return omega_hat * theta."
    if case == 3 and np.allclose(got, np.degrees(theta) * expected / theta, atol=1e-4):
        return "theta is in degrees; keep it in radians (no np.degrees)."
    if case == 3 and np.allclose(got, [expected[0], -expected[1], expected[2]], atol=1e-6):
        return ("the middle entry has the wrong sign: omega_2 is [omega]_13 = W[0, 2] "
                "(or -W[2, 0]); use lk.unskew(W).")
    if case == 2 and not np.all(np.isfinite(got)):
        return ("a division by zero: the formula with r33 needs 1 + r33 > 0, and here "
                f"diag(R) = {vec(np.diag(R))}. At a half turn 1 + r_kk = 2 omega_k^2, so use the "
                "column k of R + I with the largest 1 + r_kk: "
                "omega_hat = (column k of R + I) / sqrt(2 (1 + r_kk)).")
    if case == 2 and abs(np.linalg.norm(got) - np.pi) < 1e-6:
        return ("the angle pi is right but the axis is not: omega_hat is column k of R + I "
                "divided by sqrt(2 (1 + r_kk)), for the k with the largest 1 + r_kk (here "
                f"diag(R) = {vec(np.diag(R))}).")
    if case == 2:
        return ("this half turn did not reach case 2: at theta = pi, sin theta is ~1e-16, so "
                "(R - R^T) / (2 sin theta) divides noise by noise. Test trace(R) = -1 "
                "(c <= -1) before the general formula.")
    if case == 1:
        return "R = I has theta = 0 and no axis: return np.zeros(3) before dividing by sin theta."
    return ("compare your three branches with the formulas above; check which case this R "
            "falls into (trace(R) = 1 + 2 cos theta).")


def _log_problem(fn, label, case, R) -> str | None:
    """Why ``fn`` is wrong on one rotation, or None when it is right."""
    expected = log_so3(R)
    try:
        with np.errstate(all="ignore"):       # a NaN is reported below, not warned about
            got = fn(R.copy())
    except Exception as exc:  # noqa: BLE001 - any failure of student code is feedback
        return (f"{label}: your function raised {type(exc).__name__}: {exc}\nR =\n{np.round(R, 4)}\n"
                "Likely cause: " + _log_hint(case, np.full(3, np.nan), expected, R))
    if got is None:
        return f"{label}: your function returned None. Did you forget `return`?"
    try:
        arr = np.asarray(got, dtype=float)
    except (TypeError, ValueError):
        return f"{label}: expected a 3-vector of numbers, got a {type(got).__name__}."
    if arr.shape == (3, 3):
        return (f"{label}: you returned a 3x3 matrix; return the 3-vector omega_hat * theta "
                "(lk.unskew reads it off [omega_hat] theta).")
    if arr.shape != (3,):
        return f"{label}: expected a 3-vector, got an array of shape {arr.shape}."
    if not np.all(np.isfinite(arr)):
        return (f"{label}: your result {vec(arr)} contains NaN or infinity.\nLikely cause: "
                + _log_hint(case, arr, expected, R))
    ok = np.allclose(arr, expected, atol=1e-9) or (case == 2 and np.allclose(arr, -expected, atol=1e-9))
    if ok:
        return None
    return (f"{label}: expected {vec(expected)} (theta = {np.linalg.norm(expected):.4f} rad), "
            f"got {vec(arr)}.\nLikely cause: " + _log_hint(case, arr, expected, R))


def check_log_so3(fn) -> None:
    """Self-check of ``fn(R) -> omega_hat * theta`` (3-vector) on rotations of all three cases.

    At theta = pi both +omega_hat * pi and -omega_hat * pi are right. Prints one line: correct,
    not yet written, or the first case that fails and why. Never raises.
    """
    if not is_function(fn):
        return
    cases = _log_cases()
    if is_blank(fn, np.eye(3)):
        return
    for label, case, R in cases:
        problem = _log_problem(fn, label, case, R)
        if problem:
            not_right_yet(problem)
            return
    counts = [sum(c == k for _, c, _ in cases) for k in (1, 2, 3)]
    print(f"{function_name(fn)}: correct in all three cases "
          f"({counts[0]} identity, {counts[1]} half turns, {counts[2]} general rotations)")


# --------------------------------------------------------------------------- exponentials

def _matrix_cases(fn, cases, reference, hint, what: str) -> None:
    """Compare ``fn(*args)`` with ``reference(*args)`` (same-shape arrays) on every case."""
    if not is_function(fn):
        return
    first = next(iter(cases.values()))
    if is_blank(fn, *first):
        return
    name = function_name(fn)
    for label, args in cases.items():
        expected = np.asarray(reference(*args), dtype=float)
        try:
            with np.errstate(all="ignore"):
                got = fn(*[a.copy() if isinstance(a, np.ndarray) else a for a in args])
        except Exception as exc:  # noqa: BLE001 - feedback
            not_right_yet(f"{name} raised {type(exc).__name__}: {exc} ({label}).")
            return
        arr = returned_array(got, name, what, f" ({label})", "`return`", float)
        if arr is None:
            return
        if arr.shape != expected.shape:
            not_right_yet(f"{name} should return {what} of shape {expected.shape}, got shape {arr.shape} ({label}).")
            return
        if not np.allclose(arr, expected, atol=1e-9):
            diff = np.abs(arr - expected)
            i = np.unravel_index(np.argmax(np.where(np.isfinite(diff), diff, np.inf)), diff.shape)
            advice = hint(arr, expected, args)
            not_right_yet(f"{name} is wrong for {label}: the largest difference is at {list(map(int, i))}, "
                   f"expected {expected[i]:.6f}, got {arr[i]:.6f}."
                   + (f"\nLikely cause: {advice}" if advice else ""))
            return
    print(f"{name}: correct in all {len(cases)} cases ({', '.join(cases)})")


def _rodrigues_hint(got, expected, args) -> str:
    if np.allclose(got, expected.T, atol=1e-9):
        return "the result is transposed: R = I + sin(theta) [w] + (1 - cos theta) [w]^2 (plus sin, not minus)."
    _, theta = args
    if np.allclose(got, np.asarray(exp_so3(np.asarray(args[0]) * np.radians(theta))), atol=1e-9):
        return "theta arrives in radians: do not convert it."
    return "check the three terms I, sin(theta) [w] and (1 - cos theta) [w]^2 (note [w]^2 = [w] @ [w])."


def check_rodrigues(fn) -> None:
    """Self-check of ``fn(omega_hat, theta) -> R`` (3, 3), Rodrigues' formula for a unit axis
    and an angle in radians, against :func:`labkit.lie.exp_so3`. Prints; never raises."""
    axes = {"30 deg about (0, sqrt(3)/2, 1/2)": (np.array([0.0, np.sqrt(3) / 2, 0.5]), np.radians(30)),
            "90 deg about z": (np.array([0.0, 0.0, 1.0]), np.pi / 2),
            "-2.5 rad about (1, 2, 2)/3": (np.array([1.0, 2.0, 2.0]) / 3, -2.5),
            "pi about (0.6, 0.8, 0)": (np.array([0.6, 0.8, 0.0]), np.pi)}
    _matrix_cases(fn, axes, lambda w, t: exp_so3(w * t), _rodrigues_hint, "a 3x3 rotation matrix")


def _exp_se3_hint(got, expected, args) -> str:
    S, theta = args
    if not np.allclose(got[:3, :3], expected[:3, :3], atol=1e-9):
        return "the rotation part is off: it is Rodrigues' formula e^{[omega] theta}, as in 0.2."
    if np.allclose(got[:3, 3], np.asarray(S)[3:] * theta, atol=1e-9):
        return ("the translation is v theta: that holds only for omega = 0. With a rotation it is "
                "G(theta) v, G = I theta + (1 - cos theta)[omega] + (theta - sin theta)[omega]^2.")
    if np.allclose(got[:3, 3], -expected[:3, 3], atol=1e-9):
        return "the translation has the wrong sign: p = G(theta) v."
    if not np.any(np.asarray(S)[:3]):
        return "for a prismatic screw (omega = 0) the translation is simply v theta, with no rotation."
    return "check G(theta) = I theta + (1 - cos theta)[omega] + (theta - sin theta)[omega]^2, and p = G v."


def check_exp_se3(fn) -> None:
    """Self-check of ``fn(S, theta) -> T`` (4, 4), the SE(3) exponential of a screw axis ``S``
    (6,) (unit omega, or omega = 0 and unit v) over ``theta``, against
    :func:`labkit.lie.exp_se3`, for revolute, pitched and prismatic screws. Prints; never raises."""
    w, q = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    tilt = np.array([1.0, 2.0, 2.0]) / 3
    cases = {"a revolute screw about z through (1, 0, 0), 90 deg":
                 (np.concatenate([w, -np.cross(w, q)]), np.pi / 2),
             "a screw of pitch 0.5 about z through (1, 0, 0), 90 deg":
                 (np.concatenate([w, -np.cross(w, q) + 0.5 * w]), np.pi / 2),
             "a revolute screw about (1, 2, 2)/3 through (0.3, -0.2, 0.5), -2 rad":
                 (np.concatenate([tilt, -np.cross(tilt, [0.3, -0.2, 0.5])]), -2.0),
             "a prismatic screw along (0, 0.6, 0.8), 0.3 m": (np.array([0.0, 0, 0, 0, 0.6, 0.8]), 0.3)}
    _matrix_cases(fn, cases, exp_se3, _exp_se3_hint, "a 4x4 transform")
