"""The screw-table problem: ``fn() -> (M, S_list)``, judged joint by joint.

:class:`ValueScrews` is what is known of the answer where the chain is at hand (an
:class:`~labkit.grading.expected.ExpectedReference` gives a ``DigestScrews`` with the same
questions); :class:`ScrewsProblem` says which joint's omega or v is wrong and how
(direction, sign of v = -omega x q, a length), rows given for columns, or M, without
printing the answer.
"""

from __future__ import annotations

import numpy as np

import labkit.grading.feedback as fb
from labkit.chain import Chain
from labkit.grading.kinds import ProblemKind
from labkit.grading.problems.base import POSE_TOL, Case, Problem, Verdict, is_expected_reference, shown_type_name
from labkit.grading.results import ResultKind, Returned

__all__ = ["ValueScrews", "ScrewsProblem"]


class ValueScrews:
    """A screw table's answer, known: the chain's ``M`` and ``S_list``, within ``tol``."""

    def __init__(self, M: np.ndarray, S: np.ndarray, tol: float):
        self.M, self.S, self.tol = np.asarray(M, dtype=float), np.asarray(S, dtype=float), tol

    def _close(self, a, b) -> bool:
        a = np.asarray(a, dtype=float)
        return a.shape == np.shape(b) and bool(np.all(np.abs(a - b) <= self.tol))

    def m_rotation_is(self, R) -> bool:
        return self._close(R, self.M[:3, :3])

    def m_position_is(self, p) -> bool:
        return self._close(p, self.M[:3, 3])

    def omega_is(self, i: int, w) -> bool:
        return self._close(w, self.S[:3, i])

    def v_is(self, i: int, v) -> bool:
        return self._close(v, self.S[3:, i])

    def v_direction_is(self, i: int, u) -> bool | None:
        vr = self.S[3:, i]
        norm = float(np.linalg.norm(vr))
        return None if norm <= self.tol else self._close(u, vr / norm)



class ScrewsProblem(Problem):
    """``fn() -> (M, S_list)``: a chain's home pose ``(4, 4)`` and space screws ``(6, n)``.

    Judged joint by joint against ``reference`` (a :class:`~labkit.chain.Chain`, or an
    :class:`~labkit.grading.expected.ExpectedReference`): the feedback names the joint whose
    omega or v is wrong and how (direction, sign of v = -omega x q, a length), rows given
    for columns, or M, without printing the answer.
    """

    what = "the home pose M (4x4) and the screws S_list (6xn, one column per joint)"
    kind = ProblemKind.SCREWS

    def __init__(self, reference, tol: float = POSE_TOL):
        if isinstance(tol, bool) or not (isinstance(tol, (int, float)) and tol > 0):
            raise ValueError(f"tol must be a positive number, got {tol!r}")
        self.tol = float(tol)
        if isinstance(reference, Chain):
            self.chain, self.n, self.name = reference, reference.n, reference.name
            self.key = ValueScrews(reference.M, reference.S_list, self.tol)
        elif is_expected_reference(reference):
            self.chain, self.n, self.name = None, reference.n, reference.title
            self.key = reference.screws(self.tol)
        else:
            raise TypeError(f"reference must be a labkit Chain or the name of a reference (a str), "
                            f"got {type(reference).__name__}")

    def cases(self, configs=None) -> list[Case]:
        if configs is not None:
            raise ValueError("a screw-table check takes no configurations")
        return [Case("screws", (), "at home")]

    def judge(self, name, cases, calls, timeout, budget, echo: bool = False) -> Verdict:
        call = calls[0]
        n = self.n
        problem = fb.call_problem(call, name, timeout, budget, echo=echo)
        if problem:
            return Verdict(False, problem, [False])
        r = call.returned
        if r.kind != ResultKind.TUPLE or len(r.items) != 2:
            what = r.type_name if echo else shown_type_name(r.type_name)
            got = "None" if r.kind == ResultKind.NONE else f"a {what}" + (f" of shape {r.shape}" if r.shape else "")
            return Verdict(False, f"{name} must return two things, (M, S_list), but it returned {got}. "
                                  f"End it with `return M, S_list`.", [False])
        M, S = (it.array if it.kind == ResultKind.ARRAY else None for it in r.items)
        if M is not None and S is not None and M.shape == (6, n) and S.shape == (4, 4):
            return Verdict(False, f"{name} returns (S_list, M); return them as (M, S_list), in that order.",
                           [False])
        lines = []
        if M is None or M.shape != (4, 4):
            lines.append(f"M must be a 4x4 array, got {_what(r.items[0], echo)}.")
        else:
            lines += self._home(M)
        if S is None:
            lines.append(f"S_list must be a {6}x{n} array, got {_what(r.items[1], echo)}.")
        else:
            lines += self._screws(S)
        if not lines:
            return Verdict(True, f"{name}: M and all {n} screws are right.", [True])
        head = f"{name} is not right yet:"
        return Verdict(False, "\n".join([head] + ["  - " + ln for ln in lines] + [
            "", "(Each entry must be within "
                f"{self.tol:g} of the expected value; lengths in metres. The figure gives every axis, "
                "its direction and the distances.)"]), [False])

    def _home(self, M) -> list[str]:
        out = []
        if not np.all(np.isfinite(M)):
            return ["M contains NaN or inf."]
        if np.max(np.abs(M[3] - [0, 0, 0, 1])) > self.tol:
            out.append("M's last row must be [0, 0, 0, 1].")
        if not self.key.m_rotation_is(M[:3, :3]):
            out.append("M's rotation is wrong: its columns are the axes of {b} written in {s} "
                       "coordinates, at the home configuration.")
        if not self.key.m_position_is(M[:3, 3]):
            out.append("M's position is wrong: it is where the origin of {b} sits in {s} at home "
                       "(add up the lengths along the arm).")
        return out

    def _screws(self, S) -> list[str]:
        n, key, tol = self.n, self.key, self.tol
        if S.shape != (6, n):
            if S.shape == (n, 6):
                return [f"S_list has shape {S.shape}: the screws are rows. Each screw must be a COLUMN "
                        f"(S_list[:, i] is S_(i+1)): transpose it (.T)."]
            return [f"S_list must have shape (6, {n}), one column per joint; it has shape {S.shape}."]
        if not np.all(np.isfinite(S)):
            return ["S_list contains NaN or inf."]

        def right(A, i):
            return key.omega_is(i, A[:3, i]) and key.v_is(i, A[3:, i])

        if n == 6 and all(right(S.T, i) for i in range(n)) and not all(right(S, i) for i in range(n)):
            return ["the screws are in the rows of S_list; each screw must be a COLUMN "
                    "(S_list[:, i] is S_(i+1)): transpose it (.T)."]
        out = []
        for i in range(n):
            w, v = S[:3, i], S[3:, i]
            j = f"joint {i + 1}"
            w_ok, v_ok = key.omega_is(i, w), key.v_is(i, v)
            if w_ok and v_ok:
                continue
            if key.omega_is(i, v) and key.v_is(i, w):
                out.append(f"{j}: omega and v are swapped; a screw is (omega, v), angular part first.")
            elif not w_ok:
                norm = float(np.linalg.norm(w))
                if key.omega_is(i, -w):
                    out.append(f"{j}: omega points the wrong way. It is the unit vector along the "
                               f"axis arrow in the figure (positive theta turns about it, right-hand rule).")
                elif norm > tol and abs(norm - 1) > 1e-6 and key.omega_is(i, w / norm):
                    out.append(f"{j}: omega has the right direction but length {norm:.4g}; it must "
                               f"be a unit vector.")
                else:
                    out.append(f"{j}: omega is not the direction of joint {i + 1}'s axis.")
            elif key.v_is(i, -v):
                out.append(f"{j}: v has the wrong sign: v = -omega x q (= q x omega) for a point q "
                           f"on the axis.")
            elif np.linalg.norm(v) > tol and key.v_direction_is(i, v / np.linalg.norm(v)):
                out.append(f"{j}: v points the right way but its size is wrong: check the distance "
                           f"from {{s}} to the axis (which lengths L do you add up?).")
            else:
                out.append(f"{j}: v is wrong. v = -omega x q, with q any point on joint {i + 1}'s "
                           f"axis in {{s}} coordinates.")
        return out

    def describe(self) -> str:
        return f"ScrewsProblem: M and S_list of {self.name}"


def _what(r: Returned, echo: bool = True) -> str:
    if r.kind == ResultKind.ARRAY:
        return f"an array of shape {r.shape}"
    return "None" if r.kind == ResultKind.NONE else f"a {r.type_name if echo else shown_type_name(r.type_name)}"
