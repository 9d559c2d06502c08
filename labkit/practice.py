"""Self-checks of the task notebooks' exercises, and labkit's stand-ins for unfinished ones.

Practice is not grading: a self-check never raises. It **prints** one line when the
exercise is right, "not yet written" while it still raises ``NotImplementedError``, and
otherwise what is wrong (the case, expected against got, the likely cause), so *Run All*
always reaches the end of a notebook. Poses and Jacobians are judged by
:func:`labkit.grading.check_pose` / :func:`~labkit.grading.check_jacobian` (the same feedback
as the graded problems, without their rules: practice allows any method); what is here adds
the checks that are neither (the SO(3) log, Rodrigues, the SE(3) exponential, a screw table,
MJCF text, a rendered video).

Cells after an exercise call the student's function through :func:`or_labkit`, which uses
labkit's own function instead, saying so in one line, while the exercise is unfinished.

:func:`log_so3_textbook` is the three-case logarithm exactly as the textbook prints it
(``arccos`` of the trace, ``(R - R^T) / (2 sin theta)``), kept so that a notebook can show
where those formulas lose precision without relying on the student's own version; for real
work use :func:`labkit.lie.log_so3`. :func:`three_r_mjcf` and :func:`urdf_screws` are the
worked Task 1 and Task 2 derivations, for the same purpose.
"""

from __future__ import annotations

import functools
import numbers

import numpy as np

from labkit.lie import exp_se3, exp_so3, log_so3, make_transform, rot_x, rot_z, rpy_to_matrix

__all__ = ["NOT_YET", "log_so3_textbook", "check_log_so3", "check_rodrigues", "check_exp_se3",
           "check_pose", "check_jacobian", "check_screws", "check_mjcf", "check_frames",
           "or_labkit", "three_r_mjcf", "urdf_screws"]

#: What a self-check prints (after the function's name) while the exercise is blank.
NOT_YET = "not yet written"


def _name(fn) -> str:
    name = getattr(fn, "__name__", None) or "your function"
    return "your function" if name == "<lambda>" else name


def _not_yet(name: str) -> None:
    print(f"{name}: {NOT_YET}. Replace `raise NotImplementedError()` in its cell with your code, "
          "run that cell, then this self-check again.")


def _wrong(message: str) -> None:
    text = message.strip()
    print(text if "not right yet" in text[:80] else "Not right yet. " + text)


def _returned_array(got, name: str, what: str, where: str, forgot: str, dtype=None):
    """``got`` as an array, or None after saying what is wrong with it (None, not numbers).
    ``where``: e.g. " (config a)"; ``forgot``: the line the student may have left out."""
    if got is None:
        _wrong(f"{name} returned None{where}. Did you forget {forgot}?")
        return None
    try:
        return np.asarray(got, dtype=dtype)
    except (TypeError, ValueError):
        _wrong(f"{name} should return {what}, got a {type(got).__name__}{where}.")
        return None


def _callable(fn, what: str = "your function") -> bool:
    if callable(fn):
        return True
    _wrong(f"pass {what} itself (the name, without parentheses); got a {type(fn).__name__}.")
    return False


def _blank(fn, *args) -> bool:
    """True (and the "not yet written" line printed) when ``fn(*args)`` raises NotImplementedError."""
    try:
        with np.errstate(all="ignore"):
            fn(*args)
    except NotImplementedError:
        _not_yet(_name(fn))
        return True
    except Exception:  # noqa: BLE001 - reported by the check itself, with the case
        return False
    return False


def _vec(x) -> str:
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
                print(f"{_name(fn)} is {NOT_YET}: the cells below use {label} instead.")
        return fallback(*args, **kwargs)

    return wrapper


# --------------------------------------------------------------------------- Task 0: SO(3) log

def log_so3_textbook(R) -> np.ndarray:
    """Exponential coordinates ``omega_hat * theta`` (3,) of a rotation ``R`` (3, 3), by the
    textbook's three cases. In case 2 (theta = pi) the axis comes from the column ``k`` of
    ``R + I`` with the largest ``1 + r_kk`` (at a half turn ``1 + r_kk = 2 omega_k^2``, so that
    column is never zero and is the best conditioned)."""
    R = np.asarray(R, dtype=float)
    c = (np.trace(R) - 1) / 2
    if c >= 1:                                    # case 1: R = I, theta = 0
        return np.zeros(3)
    if c <= -1:                                   # case 2: theta = pi
        k = int(np.argmax(np.diag(R)))            # the largest 1 + r_kk
        return np.pi * (R[:, k] + np.eye(3)[:, k]) / np.sqrt(2 * (1 + R[k, k]))
    theta = np.arccos(c)                          # case 3
    W = (R - R.T) / (2 * np.sin(theta))
    return np.array([W[2, 1], W[0, 2], W[1, 0]]) * theta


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
                f"diag(R) = {_vec(np.diag(R))}. At a half turn 1 + r_kk = 2 omega_k^2, so use the "
                "column k of R + I with the largest 1 + r_kk: "
                "omega_hat = (column k of R + I) / sqrt(2 (1 + r_kk)).")
    if case == 2 and abs(np.linalg.norm(got) - np.pi) < 1e-6:
        return ("the angle pi is right but the axis is not: omega_hat is column k of R + I "
                "divided by sqrt(2 (1 + r_kk)), for the k with the largest 1 + r_kk (here "
                f"diag(R) = {_vec(np.diag(R))}).")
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
        return (f"{label}: your result {_vec(arr)} contains NaN or infinity.\nLikely cause: "
                + _log_hint(case, arr, expected, R))
    ok = np.allclose(arr, expected, atol=1e-9) or (case == 2 and np.allclose(arr, -expected, atol=1e-9))
    if ok:
        return None
    return (f"{label}: expected {_vec(expected)} (theta = {np.linalg.norm(expected):.4f} rad), "
            f"got {_vec(arr)}.\nLikely cause: " + _log_hint(case, arr, expected, R))


def check_log_so3(fn) -> None:
    """Self-check of ``fn(R) -> omega_hat * theta`` (3-vector) on rotations of all three cases.

    At theta = pi both +omega_hat * pi and -omega_hat * pi are right. Prints one line: correct,
    not yet written, or the first case that fails and why. Never raises.
    """
    if not _callable(fn):
        return
    cases = _log_cases()
    if _blank(fn, np.eye(3)):
        return
    for label, case, R in cases:
        problem = _log_problem(fn, label, case, R)
        if problem:
            _wrong(problem)
            return
    counts = [sum(c == k for _, c, _ in cases) for k in (1, 2, 3)]
    print(f"{_name(fn)}: correct in all three cases "
          f"({counts[0]} identity, {counts[1]} half turns, {counts[2]} general rotations)")


# --------------------------------------------------------------------------- Task 0: exponentials

def _matrix_cases(fn, cases, reference, hint, what: str) -> None:
    """Compare ``fn(*args)`` with ``reference(*args)`` (same-shape arrays) on every case."""
    if not _callable(fn):
        return
    first = next(iter(cases.values()))
    if _blank(fn, *first):
        return
    name = _name(fn)
    for label, args in cases.items():
        expected = np.asarray(reference(*args), dtype=float)
        try:
            with np.errstate(all="ignore"):
                got = fn(*[a.copy() if isinstance(a, np.ndarray) else a for a in args])
        except Exception as exc:  # noqa: BLE001 - feedback
            _wrong(f"{name} raised {type(exc).__name__}: {exc} ({label}).")
            return
        arr = _returned_array(got, name, what, f" ({label})", "`return`", float)
        if arr is None:
            return
        if arr.shape != expected.shape:
            _wrong(f"{name} should return {what} of shape {expected.shape}, got shape {arr.shape} ({label}).")
            return
        if not np.allclose(arr, expected, atol=1e-9):
            diff = np.abs(arr - expected)
            i = np.unravel_index(np.argmax(np.where(np.isfinite(diff), diff, np.inf)), diff.shape)
            advice = hint(arr, expected, args)
            _wrong(f"{name} is wrong for {label}: the largest difference is at {list(map(int, i))}, "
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


# --------------------------------------------------------------------------- poses, Jacobians, screws

def _first_config(configs):
    from labkit.grading import as_configs

    cfgs = as_configs(configs)
    return cfgs[0].theta if cfgs else None


def _graded_check(kind: str, fn, configs, reference, tol) -> None:
    from labkit import grading

    if not _callable(fn):
        return
    try:
        first = _first_config(configs)
    except Exception:  # noqa: BLE001 - bad configs are reported by the check itself
        first = None
    if first is not None and _blank(fn, np.array(first, dtype=float)):
        return
    check = grading.check_pose if kind == "pose" else grading.check_jacobian
    try:
        check(fn, configs, reference=reference, tol=tol, rules=grading.NO_RULES)
    except AssertionError as exc:
        _wrong(str(exc))


def check_pose(fn, configs, *, reference, tol: float | None = None) -> None:
    """Self-check of a forward-kinematics function ``fn(theta) -> (4, 4)`` at ``configs`` (a
    dict label -> theta in radians, or a list), against ``reference`` (a
    :class:`~labkit.chain.Chain` or a function ``theta -> (4, 4)``), with the feedback of
    :func:`labkit.grading.check_pose` and no rules (any method). Prints; never raises."""
    _graded_check("pose", fn, configs, reference, tol)


def check_jacobian(fn, configs, *, reference, tol: float | None = None) -> None:
    """Self-check of a space-Jacobian function ``fn(theta) -> (6, n)``; as :func:`check_pose`."""
    _graded_check("jacobian", fn, configs, reference, tol)


def check_screws(fn, *args, reference) -> None:
    """Self-check of ``fn(*args) -> (S_list, M, ...)``: the space screws (6, n) and home pose (4, 4)
    of ``reference`` (a :class:`~labkit.chain.Chain`), judged joint by joint by
    :func:`labkit.grading.check_screws`. Prints; never raises."""
    from labkit import grading

    if not _callable(fn) or _blank(fn, *args):
        return

    def adapted():
        out = fn(*args)
        if isinstance(out, tuple) and len(out) >= 2:
            return out[1], out[0]                 # grading's order is (M, S_list)
        return out

    adapted.__name__ = _name(fn)
    try:
        grading.check_screws(adapted, reference=reference, rules=grading.NO_RULES)
    except AssertionError as exc:
        _wrong(str(exc).replace("(M, S_list)", "(S_list, M)"))


# --------------------------------------------------------------------------- Task 2: MJCF, video

def check_mjcf(make_xml, *, site: str, reference, configs, nq: int | None = None,
               name: str | None = None) -> None:
    """Self-check of MJCF text: ``make_xml()`` returns a model's XML; MuJoCo compiles it
    (``mujoco.MjModel.from_xml_string``), and the pose of ``site`` read with the raw API
    (``qpos`` = theta, ``mj_kinematics``, ``site_xpos``/``site_xmat``) is compared with
    ``reference`` (a Chain or a function ``theta -> (4, 4)``) at ``configs``, as
    :func:`check_pose`. ``nq``: the number of joint values the model must have (default: the
    length of the first configuration). ``name``: the exercise's name in the messages (default:
    ``make_xml``'s). Prints; never raises."""
    from labkit import gl

    gl.ensure_configured()
    import mujoco

    if not _callable(make_xml, "the function that returns the MJCF text"):
        return
    name = name or _name(make_xml)
    try:
        xml = make_xml()
    except NotImplementedError:
        _not_yet(name)
        return
    except Exception as exc:  # noqa: BLE001 - feedback
        _wrong(f"{name} raised {type(exc).__name__}: {exc}")
        return
    if not isinstance(xml, str):
        _wrong(f"{name} should return the MJCF text (a str), got a {type(xml).__name__}.")
        return
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as err:
        _wrong(f"MuJoCo could not read the MJCF from {name}:\n{err}")
        return
    first = _first_config(configs)
    want = len(first) if nq is None else int(nq)
    if model.nq != want:
        _wrong(f"the model should have {want} joint values (qpos), it has {model.nq}: is every "
               "joint a hinge, inside the right body?")
        return
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if sid < 0:
        sites = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(model.nsite)]
        _wrong(f"the model has no site named {site!r} (its sites: {sites}): add "
               f"<site name=\"{site}\" .../>.")
        return
    data = mujoco.MjData(model)

    def site_pose(theta):
        data.qpos[:] = theta
        mujoco.mj_kinematics(model, data)
        return make_transform(data.site_xmat[sid].reshape(3, 3), data.site_xpos[sid])

    site_pose.__name__ = f"site {site!r} of your MJCF"
    check_pose(site_pose, configs, reference=reference)


def check_frames(fn, model, traj, *, width: int = 160, height: int = 120) -> None:
    """Self-check of a render loop ``fn(model, data, traj, width, height) -> frames``: one
    ``(height, width, 3)`` uint8 image per row of ``traj`` (T, nq), each showing ``model`` at
    that configuration from the model's default free camera. Compared with MuJoCo's own
    ``mujoco.Renderer`` loop on the same frames (a few grey levels of difference are
    allowed). Prints; never raises."""
    from labkit import gl

    gl.ensure_configured()
    import mujoco

    if not _callable(fn):
        return
    name = _name(fn)
    traj = np.asarray(traj, dtype=float)
    if traj.ndim != 2 or traj.shape[1] != model.nq:
        raise ValueError(f"traj must have shape (T, {model.nq}), got {traj.shape}")
    data = mujoco.MjData(model)
    try:
        frames = fn(model, data, traj, width, height)
    except NotImplementedError:
        _not_yet(name)
        return
    except Exception as exc:  # noqa: BLE001 - feedback
        _wrong(f"{name} raised {type(exc).__name__}: {exc}")
        return
    arr = _returned_array(frames, name, "a list of images", "", "`return frames`")
    if arr is None:
        return
    want = (len(traj), height, width, 3)
    if arr.shape != want:
        _wrong(f"{name} should return {len(traj)} images of shape ({height}, {width}, 3), one per "
               f"configuration; got an array of shape {arr.shape}.")
        return
    if arr.dtype != np.uint8:
        _wrong(f"{name} should return the images as renderer.render() gives them (uint8), got {arr.dtype}.")
        return
    if len(arr) > 1 and np.all(arr == arr[:1]):
        _wrong(f"all {len(arr)} frames are the same picture: write each theta into data.qpos and "
               "call mujoco.mj_forward(model, data) before renderer.update_scene(data).")
        return
    reference = _reference_frames(model, traj, width, height)
    # distance[k, j]: mean grey-level difference of frame k and MuJoCo's picture of traj[j].
    # Quality settings (shadows, multisampling) change a few levels; another pose changes more.
    distance = np.abs(arr[:, None].astype(np.int16) - reference[None].astype(np.int16)).mean(axis=(2, 3, 4))
    nearest = distance.argmin(axis=1)
    bad = [k for k in range(len(traj)) if nearest[k] != k or distance[k, k] > 25]
    if not bad:
        print(f"{name}: correct, {len(traj)} frames of {width}x{height}, each the configuration it "
              "should show")
        return
    k = bad[0]
    _wrong(f"frame {k} does not show traj[{k}] (mean difference {distance[k, k]:.0f} grey levels from "
           f"MuJoCo's own picture of it{'; it looks like traj[%d]' % nearest[k] if nearest[k] != k else ''}): "
           "write traj[k] into data.qpos, call mujoco.mj_forward, then renderer.update_scene(data) "
           "(the default free camera) and renderer.render(), once per configuration, in order.")


def _reference_frames(model, traj, width, height) -> np.ndarray:
    import mujoco

    g, q = model.vis.global_, model.vis.quality
    saved = (g.offwidth, g.offheight, q.offsamples)
    g.offwidth, g.offheight, q.offsamples = max(g.offwidth, width), max(g.offheight, height), 0
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    finally:
        g.offwidth, g.offheight, q.offsamples = saved
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    data = mujoco.MjData(model)
    out = []
    for theta in traj:
        data.qpos[:] = theta
        mujoco.mj_forward(model, data)
        renderer.update_scene(data)
        out.append(renderer.render())
    renderer.close()
    return np.stack(out)


# --------------------------------------------------------------------------- worked derivations

def three_r_mjcf(L1: float = 1.0, L2: float = 1.0, wrist: str = "") -> str:
    """MJCF of the 3R arm of MR Example 4.1 (Task 2.1), body frames parallel to the world at
    home, site ``ee`` the tool frame; ``wrist``: MJCF text placed inside ``link3``. Lengths
    in metres, angles in the file in degrees."""
    for value, what in ((L1, "L1"), (L2, "L2")):
        if not (isinstance(value, numbers.Real) and np.isfinite(value) and value > 0):
            raise ValueError(f"{what} must be a positive length in metres, got {value!r}")
    if not isinstance(wrist, str):
        raise TypeError(f"wrist must be MJCF text (a str), got {type(wrist).__name__}")
    return f"""
<mujoco model="three_r">
  <compiler angle="degree"/>
  <visual>
    <global azimuth="120" elevation="-25"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" pos="0 0 -1.5" size="3 3 0.05" rgba="0.2 0.3 0.4 1"/>
    <body name="link1" pos="0 0 0">
      <joint name="joint1" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0  {L1} 0 0" size="0.05" rgba="0.85 0.55 0.15 1"/>
      <body name="link2" pos="{L1} 0 0">
        <joint name="joint2" type="hinge" axis="0 -1 0"/>
        <geom type="capsule" fromto="0 0 0  0 0 {-L2}" size="0.05" rgba="0.85 0.55 0.15 1"/>
        <body name="link3" pos="0 0 {-L2}">
          <joint name="joint3" type="hinge" axis="1 0 0"/>
          <geom type="cylinder" fromto="-0.07 0 0  0.07 0 0" size="0.07" rgba="0.2 0.3 0.8 1"/>
          <site name="ee" pos="0 0 0" euler="0 90 0" size="0.03" rgba="0.1 0.8 0.2 1"/>
          {wrist}
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def urdf_screws(joints):
    """Screws, home pose and link home poses of a URDF joint path (Task 1.2's propagation).

    ``joints``: :class:`~labkit.urdf.UrdfJoint` objects from the base outwards (e.g.
    ``robot.path("base_link", "gripper_link")``), revolute or prismatic. Returns
    ``(S_list (6, n), M (4, 4), {child link: home pose (4, 4)})`` in the base frame, metres.
    """
    T = np.eye(4)
    screws, homes = [], {}
    for joint in joints:
        T = T @ make_transform(rpy_to_matrix(joint.rpy), joint.xyz)
        axis = np.asarray(joint.axis, dtype=float)
        omega = T[:3, :3] @ (axis / np.linalg.norm(axis))
        if joint.type == "prismatic":
            screws.append(np.concatenate([np.zeros(3), omega]))
        else:
            screws.append(np.concatenate([omega, -np.cross(omega, T[:3, 3])]))
        homes[joint.child] = T.copy()
    if not screws:
        raise ValueError("joints is empty: pass the joints of a path, e.g. robot.path(base, tip)")
    return np.column_stack(screws), T, homes
