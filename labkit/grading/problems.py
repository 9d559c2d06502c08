"""Kinds of graded problems: what the answer is, its shape, how to compare, known mistakes.

One object per kind of problem; a new kind (say, inverse kinematics compared through FK in
Lab 3) is a new subclass of :class:`Problem`, not edits to functions that switch on a string.
It may live in the course's own notebook: :class:`Problem` documents the two methods a kind
defines and the public helpers (cases from configurations, what a call returned, the
failure message) it builds on; docs/authoring.md walks through an example.

* :class:`PoseProblem` — ``fn(theta) -> (4, 4)`` against a reference pose function.
* :class:`JacobianProblem` — ``fn(theta) -> (6, n)`` against a reference Jacobian.
* :class:`ScrewsProblem` — ``fn() -> (M, S_list)`` against a chain's home pose and screws,
  judged joint by joint.

References: a :class:`~labkit.chain.Chain` (its ``fk``/``jacobian``; typical POE and
Jacobian mistakes are recognised), an :class:`~labkit.grading.expected.ExpectedReference`
(the same, known only as digests at the notebook's visible configurations: a student's
labkit, see :mod:`labkit.grading.expected`), any function ``theta -> array`` (no mistakes
known), or a frame of a MuJoCo model (:class:`FrameReference`, e.g. :func:`menagerie_site`,
or :func:`model_frame` for a frame the student names).

A problem judges plain data (:class:`~labkit.grading.runner.Call` records), so the same
code decides in a student's notebook and in the trusted grader. What the feedback says:
the configuration (visible ones only), the wrong entries, joints or columns, the likely
cause, the size of the error where the reference is at hand — never an expected value.
Hidden configurations are summarised (how many, what went wrong) without their angles,
and the text a submission produced (exception messages, warnings, reprs) is shown only
where ``echo`` is set: in the student's own kernel, where it is their own output.
"""

from __future__ import annotations

import abc
import builtins
import functools
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

import labkit.lie as lie
from labkit.chain import Chain
from labkit.grading import feedback as fb
from labkit.grading.configs import as_configs
from labkit.grading.runner import Call, Returned

__all__ = ["Case", "Mistake", "Verdict", "Finding", "Problem", "ArrayProblem", "PoseProblem", "JacobianProblem",
           "ScrewsProblem", "ValueAnswer", "ValueScrews", "FrameReference", "SiteReference", "ModelFrame",
           "menagerie_site", "model_frame", "stated_frame",
           "POSE_TOL", "JACOBIAN_TOL"]

#: Pose checks pass when every entry of T is within this of the reference (translation in m).
#: A float64 POE or MuJoCo computation is ~1e-15 off; a real mistake is far larger.
POSE_TOL = 1e-6
#: Jacobian checks pass when every entry is within this (omega rows: 1; v rows: m).
JACOBIAN_TOL = 1e-6
#: Wrong entries listed by name in one message.
_MAX_ENTRIES = 8
#: A known mistake "explains" a result when the result is this close to the mistaken value
#: (with the reference at hand; expected data uses the bins of the problem's tolerance).
_MATCH_TOL = 1e-5


def _is_expected(reference) -> bool:
    """Whether ``reference`` is an :class:`~labkit.grading.expected.ExpectedReference` (one
    exists only once that module is imported; importing it here is not needed)."""
    mod = sys.modules.get("labkit.grading.expected")
    return mod is not None and isinstance(reference, mod.ExpectedReference)


@dataclass(frozen=True)
class Case:
    """One call to judge: a label, the positional arguments, how to describe it, and whether
    it is hidden (then its arguments are never shown)."""

    label: str
    args: tuple
    text: str
    hidden: bool = False


@dataclass(frozen=True)
class Mistake:
    """The reference recomputed with one typical mistake, and the advice for it."""

    key: str
    advice: str
    value: Callable[..., np.ndarray]


@dataclass
class Verdict:
    """The judgement of one check: ``ok``, and the message (success line or feedback)."""

    ok: bool
    message: str
    cases_ok: list[bool] = field(default_factory=list)


@dataclass
class Finding:
    """What a problem found at one case, for :meth:`Problem.verdict`.

    ``ok``: the result is right. ``problem``: for a wrong result at a visible case, what is
    wrong, in words a student can act on (may quote the submission's own output only where
    the check's ``echo`` is set); '' when ``ok``. ``hidden_problem``: the same for a hidden
    case, in fixed words (nothing of the case's arguments, nothing the submission chose);
    by default what :meth:`Problem.hidden_words` says of the call.
    """

    case: Case
    call: Call
    ok: bool
    problem: str = ""
    hidden_problem: str = ""


class Problem(abc.ABC):
    """A kind of graded problem: what a function must return, and how it is judged.

    A new kind is a subclass that defines two methods:

    * :meth:`cases` — the calls to make: one :class:`Case` per test, whose ``args`` are the
      function's positional arguments (numpy float arrays, so that the trusted grader can
      hand them to the sandboxed kernel as plain numbers: angles, a target pose, a point);
    * :meth:`judge` — the :class:`Verdict` from the plain :class:`~labkit.grading.runner.Call`
      records (what each call returned or raised), never from the live function, so the
      same code decides in the student's kernel and in the trusted grader.

    and, where a reference is computed (a model loaded, a chain's pose), :meth:`expected`,
    which the course's grading preflight calls once. The public helpers do the rest:
    :meth:`config_cases` (cases from configurations, hidden ones flagged),
    :meth:`call_problem` (why a call gave nothing: not written, raised, timed out),
    :meth:`parse_array` (a returned value as a finite float array of a given shape, or the
    message saying what came back instead) and :meth:`verdict` (the success line, or the
    failure message: the wrong cases, the likely cause, hidden cases summarised without
    their arguments). ``echo`` (in :meth:`judge`) lets a message quote what the function
    itself produced; it is set in the student's own kernel only.
    """

    #: What the function must return, for messages.
    what = "a result"
    #: The name a test cell gave the reference (``reference="six_r"``), or None.
    reference_name: str | None = None
    #: The letter naming the result's entries in messages (``T[0, 3]``).
    letter = "A"

    @abc.abstractmethod
    def cases(self, configs) -> list[Case]:
        """The cases to run for ``configs`` (what the test cell passed)."""

    @abc.abstractmethod
    def judge(self, name: str, cases: Sequence[Case], calls: Sequence[Call], timeout: float,
              budget: float, echo: bool = False) -> Verdict:
        """The verdict on the function called ``name``, from ``calls[i]`` (the call on ``cases[i]``);
        ``timeout``/``budget``: the limits it ran under (seconds per call / per check), for messages."""

    def expected(self, case: Case):
        """The reference's result at ``case``, computed now (it may load a model or build a
        chain), or None when there is nothing to compute in advance. The grading preflight
        calls it on one case of every check, so a reference that cannot be computed on the
        grading machine stops the run before any submission is graded. Default: None."""
        return None

    def describe(self) -> str:
        """One line for the grader's report."""
        return f"{type(self).__name__}: {self.what}"

    # ----------------------------------------------------------------- helpers for subclasses
    @staticmethod
    def config_cases(configs, n: int | None, args: Callable | None = None) -> list[Case]:
        """One :class:`Case` per configuration of ``configs`` (anything
        :func:`~labkit.grading.configs.as_configs` takes: named, hidden or random
        configurations), each ``n`` joint angles in rad (None: any length). ``args``: the
        call's arguments from a :class:`~labkit.grading.configs.Config` (default
        ``(config.theta,)``); e.g. ``lambda c: (chain.fk(c.theta),)`` asks for a target pose
        reached at that configuration. Hidden configurations give hidden cases (their
        arguments are never shown)."""
        make = args or (lambda c: (c.theta,))
        out = []
        for c in as_configs(configs, n):
            a = make(c)
            if not isinstance(a, tuple):
                raise TypeError(f"args must return a tuple of the call's arguments, got {type(a).__name__}")
            out.append(Case(c.label, tuple(np.asarray(x, dtype=float) for x in a), c.describe(), _is_hidden(c)))
        return out

    @staticmethod
    def call_problem(call: Call, name: str, timeout: float, budget: float, echo: bool = False) -> str:
        """Why ``call`` gave nothing to judge (not written yet, raised, timed out, crashed, not
        run), '' when it returned. ``echo``: quote the exception's message and lines."""
        return fb.call_problem(call, name, timeout, budget, echo=echo)

    def parse_array(self, returned: Returned, name: str, shape: tuple, echo: bool = False
                    ) -> tuple[np.ndarray | None, str]:
        """What ``returned`` (a call's result) is as a real, finite array of ``shape``:
        ``(array, "")``, or ``(None, message)`` saying what came back instead (None, a tuple, a
        complex or boolean array, another shape, NaN) in words naming ``name`` and
        :attr:`what`. ``echo``: the message may name the submission's own types."""
        r = returned
        if r.kind == "none":
            return None, f"{name} returned None. Did you forget `return` at the end of the function?"
        if r.kind in ("other", "tuple"):
            tname = r.type_name if echo else _safe_type(r.type_name)
            detail = (r.detail if echo else "") or (f"{len(r.items)} items" if r.kind == "tuple" else "")
            return None, (f"{name} returned a {tname}{f' ({detail})' if detail else ''}; expected a numpy "
                          f"array of shape {shape} ({self.what}).")
        if r.kind == "complex":
            imag = float(np.max(np.abs(r.array.imag))) if r.array is not None and r.array.size else 0.0
            return None, (f"{name} returned a complex array (largest imaginary part {imag:.3g}); expected real "
                          f"numbers. A complex result usually comes from np.linalg.eig or a complex constant "
                          f"(1j); compute with real arithmetic.")
        if r.kind == "bool":
            return None, f"{name} returned an array of booleans; expected floating-point numbers."
        if r.array is None:
            return None, f"{name} returned an array of shape {r.shape}; expected {shape} ({self.what})."
        got = r.array
        if got.shape != tuple(shape):
            return None, f"{name} {self.shape_problem(got.shape, tuple(shape))}"
        bad = ~np.isfinite(got)
        if bad.any():
            where = ", ".join(f"[{', '.join(str(int(i)) for i in ix)}]" for ix in np.argwhere(bad)[:4])
            return None, (f"{name} returned NaN or inf (at {where}). Typical sources: dividing by "
                          f"sin(theta) or |omega| when it is 0, or arccos of a value just outside [-1, 1].")
        return got, ""

    def shape_problem(self, s: tuple, shape: tuple) -> str:
        """The words after the function's name when it returned shape ``s`` instead of ``shape``."""
        txt = f"returned an array of shape {s}; expected {shape} ({self.what})."
        if int(np.prod(s)) == int(np.prod(shape)):
            return txt + f" The numbers are there but the shape is not: reshape to {shape}" + (
                ", or drop the extra axis." if len(s) > 2 else ".")
        return txt

    @staticmethod
    def hidden_words(call: Call) -> str:
        """What went wrong in a call at a hidden case, in fixed words ('' when it returned)."""
        if call.status == "raised":
            return ("is not written yet (raises NotImplementedError)"
                    if call.exc_type == "NotImplementedError" and not call.exc_message
                    else f"raised {_safe_type(call.exc_type)}")
        return {"timeout": "did not return within the time limit", "crashed": "crashed (its process died)",
                "skipped": "was not run (after a time-out)"}.get(call.status, "")

    def verdict(self, name: str, findings: Sequence[Finding], advice: Sequence[str] = (), footer: str = "",
                echo: bool = False) -> Verdict:
        """The :class:`Verdict` of a check from one :class:`Finding` per case.

        All right: one success line. Otherwise the failure message: a headline (wrong at k
        of N, right at which), ``advice`` (the likely causes, first one first), each wrong
        visible case (its text and its finding's ``problem``; what the function warned
        where ``echo``), the hidden ones counted by what went wrong, and ``footer`` (e.g.
        the tolerance). Never an expected value: what the findings say is the subclass's
        choice.
        """
        if not findings:
            raise ValueError("verdict needs one finding per case, got none")
        oks = [f.ok for f in findings]
        if all(oks):
            return Verdict(True, f"{name}: correct at all {len(findings)} configurations "
                                 f"({fb.labels([f.case.label for f in findings])}).", oks)
        wrong = [f for f in findings if not f.ok]
        right = [f.case.label for f in findings if f.ok]
        head = f"{name} is wrong at {len(wrong)} of {len(findings)} configurations"
        lines = [head + (f" (right at {fb.labels(right)})." if right else ".")]
        if advice:
            lines.append("Likely cause: " + advice[0])
            lines += ["Or: " + a for a in advice[1:]]
        lines.append("")
        visible = [f for f in wrong if not f.case.hidden]
        for f in visible[:fb.MAX_DETAILED]:
            lines.append(f.case.text)
            lines.append("    " + (f.problem or "wrong").replace("\n", "\n    "))
            if echo and fb.capture_note(f.call):
                lines.append(fb.capture_note(f.call))
        if len(visible) > fb.MAX_DETAILED:
            lines.append(f"... also wrong at {fb.labels([f.case.label for f in visible[fb.MAX_DETAILED:]])}.")
        hidden = [f for f in wrong if f.case.hidden]
        if hidden:
            counts: dict[str, int] = {}
            for f in hidden:
                what = self.hidden_words(f.call) or f.hidden_problem or "returned a wrong result"
                counts[what] = counts.get(what, 0) + 1
            lines.append(f"At {len(hidden)} of the {sum(f.case.hidden for f in findings)} hidden "
                         f"configurations (not shown):")
            lines += [f"    {k} of them: {what}" for what, k in counts.items()]
        if footer:
            lines += ["", footer]
        return Verdict(False, "\n".join(lines).rstrip(), oks)


def _is_hidden(config) -> bool:
    hidden = getattr(config, "hidden", None)
    return bool(hidden) if hidden is not None else str(config.label).startswith("hidden")


def _safe_type(name: str) -> str:
    """An exception or value type's name when it is Python's or numpy's own; the submission
    chooses any other name, so it is not repeated where ``echo`` is off."""
    if isinstance(getattr(builtins, name, None), type) or name in ("ndarray", "matrix", "float64", "int64"):
        return name
    return "an object of its own class" if name else "?"


# =========================================================================== what is known of an answer

class ValueAnswer:
    """The expected result of one case, known (the instructor's side): ``value``, and the
    known mistakes recomputed at the case's arguments ``args`` when needed."""

    def __init__(self, value: np.ndarray, tol: float, mistakes=(), args: tuple = ()):
        self.value, self.tol, self._mistakes, self._args = np.asarray(value, dtype=float), tol, list(mistakes), args
        self._alt: list | None = None

    @property
    def shape(self):
        return self.value.shape

    def entries_ok(self, got: np.ndarray) -> np.ndarray:
        return np.abs(np.asarray(got, dtype=float) - self.value) <= self.tol

    def _alternatives(self) -> list:
        if self._alt is None:
            self._alt = []
            for m in self._mistakes:
                try:
                    with np.errstate(all="ignore"):
                        alt = np.asarray(m.value(*self._args), dtype=float)
                except Exception:  # a mistake that cannot be formed here (e.g. a singular matrix)
                    alt = None
                self._alt.append((m, alt))
        return self._alt

    def explains(self, got: np.ndarray) -> list[str]:
        return [m.key for m, alt in self._alternatives()
                if alt is not None and alt.shape == got.shape and np.all(np.isfinite(alt))
                and float(np.max(np.abs(alt - got))) <= _MATCH_TOL]

    def advice(self, key: str) -> str:
        return next(m.advice for m in self._mistakes if m.key == key)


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


# =========================================================================== array problems

@dataclass
class _Outcome:
    case: Case
    call: Call
    answer: object | None            # ValueAnswer / DigestAnswer, or None: not known here
    got: np.ndarray | None = None
    mask: np.ndarray | None = None   # per entry: right
    problem: str = ""
    ok: bool = False


class ArrayProblem(Problem):
    """``fn(theta)`` returns an array compared entrywise with the reference within ``tol``.

    ``reference``: a function ``theta -> array`` or an
    :class:`~labkit.grading.expected.ExpectedReference` (then ``kind`` says which of its
    checks, ``"pose"`` or ``"jacobian"``). ``mistakes``: a function returning the known
    :class:`Mistake` list (with a function reference only).
    """

    letter = "A"
    kind = ""

    def __init__(self, reference, n: int | None, tol: float, name: str,
                 mistakes: Callable[[], list[Mistake]] | None = None):
        if isinstance(tol, bool) or not (isinstance(tol, (int, float)) and tol > 0):
            raise ValueError(f"tol must be a positive number, got {tol!r}")
        self.n, self.tol, self.name = n, float(tol), name
        self.expected_reference = reference if _is_expected(reference) else None
        self.reference = None if self.expected_reference is not None else reference
        self._mistakes = mistakes
        #: Appended to the function's name in headlines (e.g. the frame a student chose).
        self.about = ""

    @functools.cached_property
    def mistakes(self) -> list[Mistake]:
        return self._mistakes() if self._mistakes else []

    def shape(self, n: int) -> tuple[int, ...]:
        raise NotImplementedError

    def cases(self, configs) -> list[Case]:
        """One case per configuration: the call ``fn(theta)``."""
        return self.config_cases(configs, self.n)

    def answer(self, case: Case):
        """What is known of the right result at ``case``: a
        :class:`~labkit.grading.expected.ValueAnswer` (the reference at hand), a
        :class:`~labkit.grading.expected.DigestAnswer` (expected data), or None (a
        configuration the expected data does not hold)."""
        if self.expected_reference is not None:
            return self.expected_reference.answer(self.kind, case.args[0], self.tol)
        return ValueAnswer(self.reference(*case.args), self.tol, self.mistakes, case.args)

    def expected(self, case: Case) -> np.ndarray:
        """The reference's result at ``case`` (a function reference only; ValueError where only
        digests of the expected results are known)."""
        if self.reference is None:
            raise ValueError(f"{self.name}: only digests of the expected results are known here")
        return np.asarray(self.reference(*case.args), dtype=float)

    def judge(self, name, cases, calls, timeout, budget, echo: bool = False) -> Verdict:
        n = self.n if self.n is not None else int(np.size(cases[0].args[0]))
        shape = self.shape(n)
        outcomes = []
        for case, call in zip(cases, calls):
            o = _Outcome(case, call, self.answer(case))
            o.problem = fb.call_problem(call, name, timeout, budget, echo=echo and not case.hidden)
            if call.status == "ok":
                o.got, o.problem = self._result(call.returned, name, shape, echo)
                if o.got is not None and o.answer is not None:
                    o.mask = np.asarray(o.answer.entries_ok(o.got), dtype=bool)
                    o.ok = bool(o.mask.all())
            outcomes.append(o)
        unknown = [o for o in outcomes if o.answer is None]
        if unknown:
            return self._unjudged(name, outcomes, unknown, shape)
        wrong = [o for o in outcomes if not o.ok]
        if not wrong:
            return Verdict(True, f"{name}{self.about}: correct at all {len(cases)} configurations "
                                 f"({fb.labels([c.label for c in cases])}).", [True] * len(cases))
        return Verdict(False, self._failure(name, outcomes, wrong, echo), [o.ok for o in outcomes])

    def _unjudged(self, name, outcomes, unknown, shape) -> Verdict:
        """Configurations the expected data does not hold (a student's labkit has no answer key)."""
        visible = [o for o in unknown if not o.case.hidden]
        if visible:
            return Verdict(False, (
                f"{name} cannot be checked at {fb.labels([o.case.label for o in visible])}: without the answer "
                f"key, labkit knows the expected results only at the notebook's own visible configurations. "
                f"Run the locked cell that defines them (e.g. CONFIGS_DEG) again, unchanged, then this test."),
                [False] * len(outcomes))
        broken = [o for o in unknown if o.got is None]
        if broken:
            return Verdict(False, f"{name} did not return {self.what} at {len(broken)} of the "
                                  f"{len(unknown)} hidden configurations:\n" + self._hidden_summary(broken),
                           [False] * len(outcomes))
        return Verdict(True, f"{name}: ran at all {len(unknown)} hidden configurations and returned {shape} "
                             f"arrays. Whether they are right is decided by the grader when your notebook "
                             f"is graded (this labkit holds no answer key).", [True] * len(outcomes))

    # ----------------------------------------------------------------- what came back
    def _result(self, r: Returned, name: str, shape, echo: bool = True) -> tuple[np.ndarray | None, str]:
        return self.parse_array(r, name, shape, echo)

    # ----------------------------------------------------------------- the message
    def _failure(self, name, outcomes, wrong, echo) -> str:
        right = [o.case.label for o in outcomes if o.ok]
        head = f"{name}{self.about} is wrong at {len(wrong)} of {len(outcomes)} configurations"
        head += f" (right at {fb.labels(right)})." if right else "."
        advice = self._explain(outcomes)
        const = self._constant(outcomes, name)
        if const:
            advice.insert(0, const)
        if not advice:
            advice = self.generic_hints(outcomes, wrong)
        lines = [head]
        if advice:
            lines.append("Likely cause: " + advice[0])
            lines += ["Or: " + a for a in advice[1:]]
        lines.append("")
        visible = [o for o in wrong if not o.case.hidden]
        ran = [o for o in visible if o.call.status != "skipped"]
        skipped = [o for o in visible if o.call.status == "skipped"]
        problems = {o.problem for o in ran}
        if len(ran) > 1 and len(problems) == 1 and "" not in problems:
            # The same thing went wrong everywhere (not written, None, wrong shape...): say it once.
            lines.append(f"At every configuration tested ({fb.labels([o.case.label for o in ran])}):")
            lines.append("    " + ran[0].problem.replace("\n", "\n    "))
            if echo and fb.capture_note(ran[0].call):
                lines.append(fb.capture_note(ran[0].call))
        else:
            for o in ran[:fb.MAX_DETAILED]:
                lines.append(o.case.text)
                if o.problem:
                    lines.append("    " + o.problem.replace("\n", "\n    "))
                else:
                    lines += self.difference_lines(o)
                if echo and fb.capture_note(o.call):
                    lines.append(fb.capture_note(o.call))
            if len(ran) > fb.MAX_DETAILED:
                lines.append(f"... also wrong at {fb.labels([o.case.label for o in ran[fb.MAX_DETAILED:]])}.")
        if skipped:
            lines.append(f"Not run after that: {fb.labels([o.case.label for o in skipped])}.")
        hidden = [o for o in wrong if o.case.hidden]
        if hidden:
            total = sum(o.case.hidden for o in outcomes)
            lines.append(f"At {len(hidden)} of the {total} hidden configurations (not shown):")
            lines.append(self._hidden_summary(hidden))
        lines.append("")
        lines.append(f"(Passes when every entry is within {self.tol:g} of the expected value. "
                     f"Reference: {self.name}.)")
        return "\n".join(lines)

    def _hidden_summary(self, outcomes) -> str:
        """What went wrong at hidden configurations, counted, in fixed words: nothing of their
        angles, and nothing the submission chose (messages, type names, shapes)."""
        counts: dict[str, int] = {}
        for o in outcomes:
            c = o.call
            r = c.returned
            what = (self.hidden_words(c) or
                    ("returned a wrong result" + self.hidden_detail(o) if o.got is not None else
                     "returned None" if r is not None and r.kind == "none" else
                     f"did not return a finite {self.letter} of the right shape"))
            counts[what] = counts.get(what, 0) + 1
        return "\n".join(f"    {k} of them: {what}" for what, k in counts.items())

    def hidden_detail(self, o: _Outcome) -> str:
        return ""

    def _explain(self, outcomes) -> list[str]:
        """Advice from the known mistakes that reproduce the student's numbers at the failing cases."""
        failing = [o for o in outcomes if not o.ok and o.got is not None and o.answer is not None]
        if not failing:
            return []
        hits: dict[str, int] = {}
        advice: dict[str, str] = {}
        for o in failing:
            for key in o.answer.explains(o.got):
                hits[key] = hits.get(key, 0) + 1
                advice.setdefault(key, o.answer.advice(key))
        full = [k for k, h in hits.items() if h == len(failing)]
        if full:
            return [advice[k] for k in full[:2]]
        partial = sorted(hits.items(), key=lambda kh: -kh[1])
        return [f"{advice[k]} (This explains {h} of the {len(failing)} wrong configurations.)"
                for k, h in partial[:1]]

    def _constant(self, outcomes, name) -> str:
        got = [o for o in outcomes if o.got is not None]
        if len(got) < 2 or not all(np.array_equal(got[0].got, o.got) for o in got[1:]):
            return ""
        if all(o.ok for o in got):
            return ""
        return fb.advice("constant", name=name) if self._answers_differ(got) else ""

    def _answers_differ(self, outcomes) -> bool:
        if any(o.ok for o in outcomes):  # the same result is right at one, wrong at another
            return True
        values = [o.answer.value for o in outcomes]
        if all(v is not None for v in values):
            return any(float(np.max(np.abs(values[0] - v))) > 1e-6 for v in values[1:])
        return self.expected_reference.varies(self.kind, self.tol)

    def wrong_entries(self, o: _Outcome) -> str:
        idx = [tuple(int(i) for i in ix) for ix in np.argwhere(~o.mask)]
        names = ", ".join(f"{self.letter}[{', '.join(map(str, ix))}]" for ix in idx[:_MAX_ENTRIES])
        more = f" and {len(idx) - _MAX_ENTRIES} more" if len(idx) > _MAX_ENTRIES else ""
        return f"    wrong entries ({len(idx)} of {o.mask.size}): {names}{more}"

    def difference_lines(self, o: _Outcome) -> list[str]:
        return [self.wrong_entries(o)]

    def generic_hints(self, outcomes, wrong) -> list[str]:
        return []


class PoseProblem(ArrayProblem):
    """``fn(theta) -> (4, 4)`` homogeneous transform, compared with ``reference``.

    ``reference``: a :class:`~labkit.chain.Chain` (space POE), an
    :class:`~labkit.grading.expected.ExpectedReference`, a :class:`FrameReference`, a
    :class:`ModelFrame` (a frame the student names; :meth:`with_frame` gives the problem
    for a name), or any function ``theta -> (4, 4)``. ``tol``: per entry (translation in m).
    """

    what = "a homogeneous transform"
    letter = "T"
    kind = "pose"

    def __init__(self, reference, tol: float = POSE_TOL):
        #: The frame reference (MuJoCo), if any; and, for a frame the student names, the
        #: :class:`ModelFrame` and the name of the variable that states it.
        self.frame: FrameReference | None = None
        self.model_frame: ModelFrame | None = None
        self.frame_var: str | None = None
        #: What a judgement without a chosen frame says (default: the grader's words).
        self.unbound_note = ""
        if isinstance(reference, Chain):
            super().__init__(reference.fk, reference.n, tol, reference.name,
                             functools.partial(chain_pose_mistakes, reference))
        elif _is_expected(reference):
            super().__init__(reference, reference.n, tol, reference.title)
        elif isinstance(reference, FrameReference):
            super().__init__(reference.pose, reference.n, tol, reference.name, reference.mistakes)
            self.frame = reference
            if reference.chosen_by:
                self.about = f" (pose of {reference.kind} {reference.frame!r}, named in {reference.chosen_by})"
        elif isinstance(reference, ModelFrame):
            super().__init__(None, reference.n, tol, f"{reference.model_name}: the frame named by {reference.frame_var}")
            self.model_frame, self.frame_var = reference, reference.frame_var
        elif callable(reference):
            super().__init__(reference, None, tol, getattr(reference, "__name__", "the reference function"))
        else:
            raise TypeError(f"reference must be a labkit Chain, the name of a reference (a str), a frame "
                            f"(grading.menagerie_site / grading.model_frame) or a function theta -> (4, 4), "
                            f"got {type(reference).__name__}")

    def with_frame(self, name) -> "PoseProblem":
        """For a problem on a :class:`ModelFrame`: the problem on the frame called ``name``
        (what the student set ``frame_var`` to). ValueError, naming the choices, when ``name``
        is not one of them."""
        if self.model_frame is None:
            raise ValueError("this problem's reference is not a frame the student names")
        problem = PoseProblem(self.model_frame.with_frame(name), self.tol)
        problem.reference_name = self.reference_name
        return problem

    def expected(self, case):
        """The reference's pose at ``case``; for a frame the student names and not chosen yet
        (:meth:`with_frame`), None: the model is loaded, the frame is not known."""
        if self.model_frame is not None:
            return None
        return super().expected(case)

    def judge(self, name, cases, calls, timeout, budget, echo: bool = False) -> Verdict:
        if self.model_frame is not None:   # no frame known: nothing to compare with
            var = self.frame_var
            note = self.unbound_note or (
                f"{name} was not judged: the grader did not learn which frame it returns the pose of. Set "
                f"{var} to the frame's name, a str such as {var} = \"attachment_site\", in the solution "
                f"cell, and run the notebook from top to bottom. The choices: {self.model_frame.choices_text()}.")
            problems = [fb.call_problem(c, name, timeout, budget, echo=echo and not case.hidden)
                        for case, c in zip(cases, calls)]
            if all(problems):   # nothing came back to compare anyway (not written, raised, ...): say it first
                note = problems[0] + "\n\n" + note
            return Verdict(False, note, [False] * len(cases))
        return super().judge(name, cases, calls, timeout, budget, echo)

    def answer(self, case):
        if self.model_frame is not None:
            raise RuntimeError(f"the frame is not chosen yet: build the problem for the value of "
                               f"{self.frame_var} with .with_frame(name) before judging")
        return super().answer(case)

    def shape(self, n):
        return (4, 4)

    def shape_problem(self, s, shape):
        txt = super().shape_problem(s, shape)
        extra = {(3, 4): " The bottom row [0, 0, 0, 1] is missing.",
                 (3, 3): " That is only the rotation; add the position and the row [0, 0, 0, 1].",
                 (6, 6): " A 6x6 matrix looks like a Jacobian or an adjoint, not a pose.",
                 (3,): " That is a position; build the 4x4 T = [[R, p], [0, 1]].",
                 (7,): " That is a position + quaternion; build the 4x4 T = [[R, p], [0, 1]]."}
        return txt + extra.get(tuple(s), "")

    def difference_lines(self, o):
        got = o.got
        out = []
        if o.answer.value is not None:
            pos_mm = 1000.0 * float(np.linalg.norm(got[:3, 3] - o.answer.value[:3, 3]))
            if np.allclose(got[:3, :3], 0.0):   # no rotation to compare
                out.append(f"    translation error {fb.amount(pos_mm)} mm")
            else:
                rot_deg, _ = _rotation_error(o.answer.value[:3, :3], got[:3, :3])
                out.append(f"    rotation error {fb.amount(rot_deg)} deg, translation error {fb.amount(pos_mm)} mm")
        else:
            rot = "right" if o.mask[:3, :3].all() else "wrong"
            pos = "right" if o.mask[:3, 3].all() else "wrong"
            out.append(f"    the rotation block is {rot}, the position is {pos}")
        if np.allclose(got[:3, :3], 0.0):
            out.append("    the rotation block is all zeros (with MuJoCo: the kinematics were not computed "
                       "before reading; call mujoco.mj_kinematics(model, data) after setting data.qpos)")
        elif _orthonormality(got[:3, :3]) > 1e-6:
            out.append(f"    T[:3, :3] is not a rotation matrix: R^T R differs from I by "
                       f"{_orthonormality(got[:3, :3]):.3g} (multiply matrices with @, not *)")
        if np.max(np.abs(got[3] - [0, 0, 0, 1])) > self.tol:
            out.append("    the last row is not [0, 0, 0, 1]")
        return out + [self.wrong_entries(o)]

    def hidden_detail(self, o):
        rot, pos = bool(o.mask[:3, :3].all()), bool(o.mask[:3, 3].all())
        return " (rotation right, position wrong)" if rot and not pos else \
            " (position right, rotation wrong)" if pos and not rot else ""

    def _constant(self, outcomes, name):
        if self.frame is not None:   # MuJoCo: a pose that does not follow theta was not recomputed
            compared = [o for o in outcomes if o.got is not None and not o.ok]
            if compared and all(np.allclose(o.got[:3, :3], 0.0) for o in compared):
                return fb.advice("mj_not_computed", name=name)
            return fb.advice("mj_stale", name=name) if super()._constant(outcomes, name) else ""
        return super()._constant(outcomes, name)

    def generic_hints(self, outcomes, wrong):
        compared = [o for o in wrong if o.got is not None]
        if not compared:
            return []
        hints = []
        rot_ok = all(o.mask[:3, :3].all() for o in compared)
        pos_ok = all(o.mask[:3, 3].all() for o in compared)
        if rot_ok and not pos_ok:
            hints.append("the orientation is right but the position is not: check the v = -omega x q "
                         "parts of the screws, the translation of each exponential, and the position in M.")
        elif pos_ok and not rot_ok:
            hints.append("the position is right but the orientation is not: check the rotation block of M "
                         "and the rotation part of each exponential.")
        if any(o.ok and not np.any(o.case.args[0]) for o in outcomes):
            hints.append("it is right at theta = 0, so M is right; the screws or the product of "
                         "exponentials are not.")
        return hints


class JacobianProblem(ArrayProblem):
    """``fn(theta) -> (6, n)`` space Jacobian (rows ``(omega, v)``), compared with ``reference``.

    ``reference``: a :class:`~labkit.chain.Chain` (its ``jacobian``), an
    :class:`~labkit.grading.expected.ExpectedReference`, or any function ``theta -> (6, n)``.
    """

    what = "the space Jacobian, one column per joint"
    letter = "J"
    kind = "jacobian"

    def __init__(self, reference, tol: float = JACOBIAN_TOL):
        if isinstance(reference, Chain):
            super().__init__(reference.jacobian, reference.n, tol, reference.name,
                             functools.partial(chain_jacobian_mistakes, reference))
        elif _is_expected(reference):
            super().__init__(reference, reference.n, tol, reference.title)
        elif callable(reference) and not isinstance(reference, (FrameReference, ModelFrame)):  # frames give poses
            super().__init__(reference, None, tol, getattr(reference, "__name__", "the reference function"))
        else:
            raise TypeError(f"reference must be a labkit Chain, the name of a reference (a str) or a function "
                            f"theta -> (6, n), got {type(reference).__name__}")

    def shape(self, n):
        return (6, n)

    def shape_problem(self, s, shape):
        txt = super().shape_problem(s, shape)
        if len(s) == 2 and s[0] == 6 and s[1] != shape[1]:
            return txt + (f" {s[1]} columns: there must be one column per joint, {shape[1]} in all "
                          f"(check the loop range).")
        if len(s) == 2 and s[1] == shape[1] and s[0] != 6:
            return txt + " Each column must be a 6-vector twist (omega, v)."
        return txt

    def difference_lines(self, o):
        desc = []
        for c in range(o.got.shape[1]):
            w_err, v_err = not o.mask[:3, c].all(), not o.mask[3:, c].all()
            if w_err or v_err:
                desc.append(f"{c + 1} ({'omega and v' if w_err and v_err else 'omega' if w_err else 'v'})")
        return [f"    wrong columns (joint numbers, 1-based): {', '.join(desc)}"]

    def hidden_detail(self, o):
        cols = [str(c + 1) for c in range(o.mask.shape[1]) if not o.mask[:, c].all()]
        return f" (columns {', '.join(cols)})" if cols else ""

    def generic_hints(self, outcomes, wrong):
        compared = [o for o in wrong if o.got is not None]
        if not compared:
            return []
        hints = []
        if all(o.mask[:3].all() for o in compared):
            hints.append("the omega rows are right, the v rows are not: check v = -omega x q in the screws "
                         "and the [p]R block of the adjoint.")
        if all(o.mask[:, 0].all() for o in compared):
            hints.append("column 1 (= S1) is right; check the partial products e^[S1]th1 ... "
                         "e^[S(i-1)]th(i-1) and their adjoints for the later columns.")
        elif not any(o.ok for o in outcomes):
            hints.append("even column 1 is off: J_s1 must be S1 itself, whatever theta is.")
        return hints


def _orthonormality(R: np.ndarray) -> float:
    return float(np.max(np.abs(R.T @ R - np.eye(3))))


def _rotation_error(R_ref: np.ndarray, R: np.ndarray) -> tuple[float, float]:
    """(angle in deg between R_ref and R projected on SO(3), orthonormality error of R)."""
    ortho = float(np.max(np.abs(R.T @ R - np.eye(3))))
    U, _, Vt = np.linalg.svd(R)
    Rp = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0]) @ Vt
    return float(np.degrees(lie.rotation_distance(R_ref, Rp))), ortho


# =========================================================================== known mistakes

def _exp(S, th):
    return lie.exp_se3(S, th)


def _exp_naive_p(S, th):
    """exp([S] th) with the common mistake p = v th (the G(theta) factor left out)."""
    T = lie.exp_se3(np.concatenate([S[:3], np.zeros(3)]), th) if np.any(S[:3]) else np.eye(4)
    T[:3, 3] = S[3:] * th
    return T


def _product(S, th, order=None, exp=_exp):
    T = np.eye(4)
    for i in (range(S.shape[1]) if order is None else order):
        T = T @ exp(S[:, i], th[i])
    return T


def _flip_v(S: np.ndarray, k: int) -> np.ndarray:
    """``S`` with the v part of screw ``k`` negated (v = +omega x q for that joint)."""
    out = np.array(S, dtype=float)
    out[3:, k] *= -1
    return out


def chain_pose_mistakes(chain: Chain) -> list[Mistake]:
    """Typical mistakes in a space-frame POE of ``chain``, each as a function of theta."""
    S, M, B = np.array(chain.S_list), np.array(chain.M), np.array(chain.B_list)
    n = S.shape[1]
    swap = np.r_[3:6, 0:3]
    S_vplus = S.copy()
    S_vplus[3:] *= -1

    def poe(Sx, th, **kw):
        return _product(Sx, th, **kw) @ M

    def transposed_R(th):
        T = chain.fk(th)
        T[:3, :3] = T[:3, :3].T
        return T

    out = [
        Mistake("degrees_in", fb.advice("degrees_in"), lambda th: poe(S, np.radians(th))),
        Mistake("degrees_out", fb.advice("degrees_out"), lambda th: poe(S, np.degrees(th))),
        Mistake("transposed_T", fb.advice("transposed_T"), lambda th: chain.fk(th).T),
        Mistake("transposed_R", fb.advice("transposed_R"), transposed_R),
        Mistake("reversed_order", fb.advice("reversed_order"), lambda th: poe(S, th, order=range(n - 1, -1, -1))),
        Mistake("M_first", fb.advice("M_first"), lambda th: M @ _product(S, th)),
        Mistake("body_screws", fb.advice("body_screws"), lambda th: _product(B, th) @ M),
        Mistake("no_M", fb.advice("no_M"), lambda th: _product(S, th)),
        Mistake("v_w_swapped", fb.advice("v_w_swapped"), lambda th: poe(S[swap], th)),
        Mistake("v_plus", fb.advice("v_plus"), lambda th: poe(S_vplus, th)),
        Mistake("naive_p", fb.advice("naive_p"), lambda th: poe(S, th, exp=_exp_naive_p)),
        Mistake("theta_negated", fb.advice("theta_negated"), lambda th: chain.fk(-th)),
    ]
    for k in range(n):
        flip = np.ones(n)
        flip[k] = -1
        out.append(Mistake(f"joint{k + 1}_sign", fb.advice("joint_sign", k=k + 1, i=k),
                           lambda th, f=flip: chain.fk(th * f)))
    for k in range(n):
        out.append(Mistake(f"joint{k + 1}_v_sign", fb.advice("joint_v_sign", k=k + 1),
                           lambda th, k=k: poe(_flip_v(S, k), th)))
    for k in range(n):
        keep = np.ones(n)
        keep[k] = 0
        extra = (f" A loop over range({n - 1}), or range(1, {n}) with 0-based indexing, misses one joint."
                 if k in (0, n - 1) else "")
        out.append(Mistake(f"joint{k + 1}_missing", fb.advice("joint_missing", k=k + 1, extra=extra),
                           lambda th, f=keep: chain.fk(th * f)))
    return out


def _jac(S, th, adjoint=lie.adjoint, exp=_exp, skip=0, reverse=False, invert=False, upto=None):
    """The screw-method space Jacobian, optionally with one of the typical mistakes.

    Column ``i`` (0-based) uses the exponentials of joints ``range(i - skip)``, or of
    ``range(upto(i))`` when ``upto`` is given.
    """
    n = S.shape[1]
    J = np.empty((6, n))
    for i in range(n):
        T = np.eye(4)
        idx = range(min(n, upto(i))) if upto is not None else range(max(0, i - skip))
        for j in (reversed(idx) if reverse else idx):
            T = T @ exp(S[:, j], th[j])
        J[:, i] = adjoint(lie.inverse(T) if invert else T) @ S[:, i]
    return J


def _adjoint_upper(T):
    out = lie.adjoint(T)
    out[:3, 3:], out[3:, :3] = out[3:, :3], 0.0
    return out


def _adjoint_minus(T):
    out = lie.adjoint(T)
    out[3:, :3] *= -1
    return out


def chain_jacobian_mistakes(chain: Chain) -> list[Mistake]:
    """Typical mistakes in the screw-method space Jacobian of ``chain``."""
    S = np.array(chain.S_list)
    n = S.shape[1]
    swap = np.r_[3:6, 0:3]
    S_vplus = S.copy()
    S_vplus[3:] *= -1
    out = [
        Mistake("degrees_in", fb.advice("degrees_in"), lambda th: chain.jacobian(np.radians(th))),
        Mistake("degrees_out", fb.advice("degrees_out"), lambda th: chain.jacobian(np.degrees(th))),
        Mistake("body", fb.advice("body_jacobian"),
                lambda th: lie.adjoint(lie.inverse(chain.fk(th))) @ chain.jacobian(th)),
        Mistake("rows_swapped", fb.advice("rows_swapped"), lambda th: chain.jacobian(th)[swap]),
        Mistake("transposed", fb.advice("transposed_J"), lambda th: chain.jacobian(th).T),
        Mistake("columns_reversed", fb.advice("columns_reversed"), lambda th: chain.jacobian(th)[:, ::-1]),
        Mistake("v_plus", fb.advice("v_plus"), lambda th: _jac(S_vplus, th)),
        Mistake("v_w_swapped", fb.advice("v_w_swapped"), lambda th: _jac(S[swap], th)),
        Mistake("no_adjoint", fb.advice("no_adjoint"), lambda th: np.array(S)),
        Mistake("one_short", fb.advice("one_short"), lambda th: _jac(S, th, skip=1)),
        # Joint i's own exponential in column i is harmless (it leaves S_i as it is); a joint after i is not.
        Mistake("later_joint", fb.advice("later_joint"), lambda th: _jac(S, th, upto=lambda i: i + 2)),
        Mistake("full_product", fb.advice("full_product"), lambda th: _jac(S, th, upto=lambda i: n)),
        Mistake("reversed_product", fb.advice("reversed_product"), lambda th: _jac(S, th, reverse=True)),
        Mistake("adjoint_inverse", fb.advice("adjoint_inverse"), lambda th: _jac(S, th, invert=True)),
        Mistake("adjoint_layout", fb.advice("adjoint_layout"), lambda th: _jac(S, th, adjoint=_adjoint_upper)),
        Mistake("adjoint_sign", fb.advice("adjoint_sign"), lambda th: _jac(S, th, adjoint=_adjoint_minus)),
        Mistake("naive_p", fb.advice("naive_p"), lambda th: _jac(S, th, exp=_exp_naive_p)),
        Mistake("theta_negated", fb.advice("theta_negated"), lambda th: chain.jacobian(-th)),
    ]
    for k in range(n):
        out.append(Mistake(f"joint{k + 1}_v_sign", fb.advice("joint_v_sign", k=k + 1),
                           lambda th, k=k: _jac(_flip_v(S, k), th)))
    for k in range(n - 1):  # the last joint's sign does not show in J_s
        out.append(Mistake(f"joint{k + 1}_sign", fb.advice("joint_sign", k=k + 1, i=k),
                           lambda th, k=k: chain.jacobian(th * np.where(np.arange(n) == k, -1.0, 1.0))))
    return out


# =========================================================================== MuJoCo frames

class FrameReference:
    """The world pose of a frame (a site or a body) of a MuJoCo model, driven by the model's
    hinge/slide joints.

    ``model``: a compiled ``mujoco.MjModel``; ``frame``: the site's or body's name
    (a site first, when a site and a body share the name; ``kind="site"`` or ``"body"``
    decides); ``label``: how messages name the model; ``chosen_by``: the variable that named
    the frame, when a student chose it (messages then say so). Knows the MuJoCo-specific
    mistakes (the site's body instead of the site, the base frame instead of the world,
    joints in reverse order, ...). ValueError when there is no such frame.
    """

    def __init__(self, model, frame: str, label: str = "the model", kind: str | None = None,
                 chosen_by: str | None = None):
        import mujoco

        from labkit import sim

        if not isinstance(frame, str):
            raise TypeError(f"frame must be a site or body name (str), got {type(frame).__name__}")
        if kind not in (None, "site", "body"):
            raise ValueError(f"kind must be 'site', 'body' or None, got {kind!r}")
        self.kin = sim.Kinematics(model)
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, frame)
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, frame)
        if kind != "body" and sid >= 0:
            self.kind, body = "site", int(model.site_bodyid[sid])
        elif kind != "site" and bid >= 0:
            self.kind, body = "body", bid
        else:
            self.kin.pose(np.zeros(self.kin.n), **{kind or "site": frame})  # raises, naming the known ones
            raise ValueError(f"{label} has no site or body named {frame!r}")
        self.frame, self.n, self.chosen_by = frame, self.kin.n, chosen_by
        self.name = f"{label} {self.kind} {frame!r} in the MuJoCo world frame"
        self.body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body)
        root = body
        while root != 0 and int(model.body_parentid[root]) != 0:
            root = int(model.body_parentid[root])
        self.base = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, root)

    @property
    def site(self) -> str | None:
        """The site's name (None for a body frame)."""
        return self.frame if self.kind == "site" else None

    def pose(self, theta) -> np.ndarray:
        """``(4, 4)`` world pose of the frame at ``theta`` (``(n,)``, rad / m)."""
        return self.kin.pose(theta, **{self.kind: self.frame})

    __call__ = pose

    def mistakes(self) -> list[Mistake]:
        kin, where = self.kin, {self.kind: self.frame}

        def transposed_R(th):
            T = kin.pose(th, **where)
            T[:3, :3] = T[:3, :3].T
            return T

        out = [
            Mistake("degrees_in", fb.advice("degrees_in"), lambda th: kin.pose(np.radians(th), **where)),
            Mistake("degrees_out", fb.advice("degrees_out"), lambda th: kin.pose(np.degrees(th), **where)),
            Mistake("transposed_T", fb.advice("transposed_T"), lambda th: kin.pose(th, **where).T),
            Mistake("transposed_R", fb.advice("transposed_R"), transposed_R),
        ]
        if self.kind == "site":
            out.append(Mistake("site_body", fb.advice("site_body", body=self.body, site=self.frame),
                               lambda th: kin.pose(th, body=self.body)))
        out += [
            Mistake("joint_order", fb.advice("joint_order"), lambda th: kin.pose(th[::-1], **where)),
            Mistake("theta_negated", fb.advice("theta_negated"), lambda th: kin.pose(-th, **where)),
        ]
        if self.base != self.body:
            out.append(Mistake("site_base", fb.advice("site_base", base=self.base),
                               lambda th: lie.inverse(kin.pose(th, body=self.base)) @ kin.pose(th, **where)))
        return out


class SiteReference(FrameReference):
    """:class:`FrameReference` of a site (``site``: its name)."""

    def __init__(self, model, site: str, label: str = "the model"):
        super().__init__(model, site, label, kind="site")


@functools.lru_cache(maxsize=8)
def _meshless(model_name: str):
    """The Menagerie model ``model_name`` compiled without its meshes.

    Meshes only shape the visuals: body frames, joints and sites (all the kinematics) are
    unchanged, and compiling takes ~30 ms instead of ~0.7 s.
    """
    import mujoco

    from labkit import models

    if not isinstance(model_name, str):
        raise TypeError(f"model_name must be a Menagerie model's name (str), got {type(model_name).__name__}")
    spec = mujoco.MjSpec.from_file(str(models.menagerie_xml(model_name)))
    for g in list(spec.geoms):
        if g.type == mujoco.mjtGeom.mjGEOM_MESH:
            spec.delete(g)
    for m in list(spec.meshes):
        spec.delete(m)
    return spec.compile()


@functools.lru_cache(maxsize=8)
def menagerie_site(model_name: str, site: str) -> SiteReference:
    """:class:`SiteReference` of ``site`` in the MuJoCo Menagerie model ``model_name``
    (compiled once, without its meshes)."""
    return SiteReference(_meshless(model_name), site, label=model_name)


_UNSET = object()


class ModelFrame:
    """A frame of a MuJoCo Menagerie model that the student names, in the variable ``frame_var``.

    What a test cell passes as the reference of a pose check::

        grading.check_pose("fk_ur5e_mujoco", grading.named_configs(CONFIGS_DEG),
                           reference=grading.model_frame("universal_robots_ur5e", frame_var="P2_FRAME"))

    The student sets ``P2_FRAME = "attachment_site"`` (say) in their solution cell; the check
    compares their function with MuJoCo's pose of that frame. Any site or body that every
    driven joint moves may be chosen (:meth:`choices`): a frame fixed to the base would make
    the problem trivial.

    ``frame_var``: the variable's name (documented attribute, for the grader that reads the
    value from the graded kernel); ``chosen``: the value found in the caller's namespace when
    :func:`model_frame` was called (absent where it was not set). :meth:`with_frame` gives the
    :class:`FrameReference` of a name and raises ValueError, naming the choices, otherwise.
    """

    def __init__(self, model_name: str, frame_var: str, chosen=_UNSET):
        if not isinstance(frame_var, str) or not frame_var.isidentifier():
            raise ValueError(f"frame_var must be a variable name, got {frame_var!r}")
        self.model_name, self.frame_var, self.chosen = model_name, frame_var, chosen
        self._model = _meshless(model_name)   # fails now, naming the model, if it cannot be loaded

    def __repr__(self) -> str:
        return f"model_frame({self.model_name!r}, frame_var={self.frame_var!r})"

    @property
    def n(self) -> int:
        from labkit import sim

        return sim.Kinematics(self._model).n

    @property
    def is_set(self) -> bool:
        """Whether the variable was found when the reference was made."""
        return self.chosen is not _UNSET

    @functools.cached_property
    def _choices(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        import mujoco

        from labkit import sim

        model = self._model
        kin = sim.Kinematics(model)
        joint_bodies = {int(model.jnt_bodyid[j]) for j in kin.joint_ids}

        def moved_by_all(body: int) -> bool:
            chain, b = set(), body
            while True:
                chain.add(b)
                if b == 0:
                    break
                b = int(model.body_parentid[b])
            return joint_bodies <= chain

        def name(obj, i):
            return mujoco.mj_id2name(model, obj, i)

        bodies = tuple(n for b in range(model.nbody) if moved_by_all(b)
                       and (n := name(mujoco.mjtObj.mjOBJ_BODY, b)))
        sites = tuple(n for s in range(model.nsite) if moved_by_all(int(model.site_bodyid[s]))
                      and (n := name(mujoco.mjtObj.mjOBJ_SITE, s)))
        return sites, bodies

    def choices(self) -> dict[str, tuple[str, ...]]:
        """The frames that may be chosen: ``{"sites": (...), "bodies": (...)}``."""
        sites, bodies = self._choices
        return {"sites": sites, "bodies": bodies}

    def choices_text(self) -> str:
        sites, bodies = self._choices
        return (f"sites {', '.join(map(repr, sites)) or '(none)'}; bodies {', '.join(map(repr, bodies)) or '(none)'}")

    def with_frame(self, name) -> FrameReference:
        """The :class:`FrameReference` of the frame called ``name``; ValueError when ``name``
        is not a str naming one of :meth:`choices` (the message names them)."""
        shown = repr(name) if isinstance(name, str) else f"a {type(name).__name__}"
        if isinstance(name, str) and len(shown) > 60:
            shown = shown[:57] + "..."
        sites, bodies = self._choices
        if not isinstance(name, str) or name not in sites + bodies:
            raise ValueError(
                f"{self.frame_var} = {shown} does not name a frame of {self.model_name} that the arm's joints "
                f"move. Set {self.frame_var} to the name (a str) of the site or body whose pose your function "
                f"returns; the choices: {self.choices_text()}.")
        return FrameReference(self._model, name, self.model_name, kind="site" if name in sites else "body",
                              chosen_by=self.frame_var)


def stated_frame(sources: Sequence[str], frame_var: str = "P2_FRAME") -> str | None:
    """The frame name a notebook states by a literal assignment ``frame_var = "<name>"`` at the
    top level of one of its code cells (the last one wins), read without running anything;
    None when there is none. For a grader that has the cells' text but not the kernel."""
    import ast

    from labkit.grading.rules import python_source

    found = None
    for src in sources:
        try:
            tree = ast.parse(python_source(src))
        except SyntaxError:
            continue
        for stmt in tree.body:
            value = None
            if isinstance(stmt, ast.Assign) and any(isinstance(t, ast.Name) and t.id == frame_var
                                                    for t in stmt.targets):
                value = stmt.value
            elif isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name) and stmt.target.id == frame_var:
                value = stmt.value
            if value is not None:
                found = value.value if isinstance(value, ast.Constant) and isinstance(value.value, str) else None
    return found


def model_frame(model_name: str, frame_var: str = "P2_FRAME", namespace: dict | None = None) -> ModelFrame:
    """The reference of a pose check on a frame the student names: a :class:`ModelFrame`.

    ``model_name``: a MuJoCo Menagerie model (e.g. ``"universal_robots_ur5e"``).
    ``frame_var``: the variable in which the student states the frame (a site or body
    name). Its value is read from ``namespace``, by default the caller's globals — in a
    notebook, the kernel's namespace (IPython's ``user_ns``), where the student's solution
    cell set it.
    """
    import sys

    ns = namespace if namespace is not None else sys._getframe(1).f_globals
    return ModelFrame(model_name, frame_var, ns.get(frame_var, _UNSET) if isinstance(frame_var, str) else _UNSET)


# =========================================================================== screws and M

class ScrewsProblem(Problem):
    """``fn() -> (M, S_list)``: a chain's home pose ``(4, 4)`` and space screws ``(6, n)``.

    Judged joint by joint against ``reference`` (a :class:`~labkit.chain.Chain`, or an
    :class:`~labkit.grading.expected.ExpectedReference`): the feedback names the joint whose
    omega or v is wrong and how (direction, sign of v = -omega x q, a length), rows given
    for columns, or M, without printing the answer.
    """

    what = "the home pose M (4x4) and the screws S_list (6xn, one column per joint)"

    def __init__(self, reference, tol: float = POSE_TOL):
        if isinstance(tol, bool) or not (isinstance(tol, (int, float)) and tol > 0):
            raise ValueError(f"tol must be a positive number, got {tol!r}")
        self.tol = float(tol)
        if isinstance(reference, Chain):
            self.chain, self.n, self.name = reference, reference.n, reference.name
            self.key = ValueScrews(reference.M, reference.S_list, self.tol)
        elif _is_expected(reference):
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
        if r.kind != "tuple" or len(r.items) != 2:
            what = r.type_name if echo else _safe_type(r.type_name)
            got = "None" if r.kind == "none" else f"a {what}" + (f" of shape {r.shape}" if r.shape else "")
            return Verdict(False, f"{name} must return two things, (M, S_list), but it returned {got}. "
                                  f"End it with `return M, S_list`.", [False])
        M, S = (it.array if it.kind == "array" else None for it in r.items)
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
    if r.kind == "array":
        return f"an array of shape {r.shape}"
    return "None" if r.kind == "none" else f"a {r.type_name if echo else _safe_type(r.type_name)}"
