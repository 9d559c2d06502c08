"""Salted digests of expected arrays: a result can be checked against them, not read off.

An expected array ``x`` is quantised with bins of width ``q`` (the caller's ``4 * tol``) and
offsets drawn from the salt so that every entry lies in the middle half of its bin; what is
stored is a salted SHA-256 digest of the bin numbers, never ``x``. A value ``y`` is in the
expected bin always when ``|y - x| <= tol`` and never when ``|y - x| > 3 tol``.

* :class:`EntryDigests`: one digest per entry (the feedback can name the entry that is off);
* :class:`WholeDigest`: one digest of a whole array (a known mistake's result, a direction);
* :class:`DigestAnswer` / :class:`DigestScrews`: the expected answer of one pose/Jacobian
  case, or of a screw table, as the problems ask about it;
* :func:`case_key`: the salted name of a configuration, so no angle is stored either.

:mod:`labkit.grading.expected` writes them into the expected data and reads them back.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["EntryDigests", "WholeDigest", "DigestAnswer", "DigestScrews", "case_key"]

_HEX = 32  # hex digits kept of each SHA-256 digest (128 bits)


def _digest(salt: bytes, context: str, bins: Sequence[int]) -> str:
    h = hashlib.sha256(salt)
    h.update(context.encode())
    h.update(b"|")
    h.update(",".join(str(int(b)) for b in bins).encode())
    return h.hexdigest()[:_HEX]


def _bins(y: np.ndarray, offsets: np.ndarray, q: float) -> np.ndarray | None:
    """Bin numbers of ``y`` (None when not finite or astronomically large)."""
    with np.errstate(all="ignore"):
        k = np.floor((np.asarray(y, dtype=float) - offsets) / q)
    if not np.all(np.isfinite(k)) or np.max(np.abs(k), initial=0) > 1e15:
        return None
    return k.astype(np.int64)


def case_key(salt: bytes, context: str, theta) -> str:
    """The salted name of a configuration (``theta`` in rad), so the data holds no angles either."""
    th = np.asarray(theta, dtype=float).ravel() + 0.0   # -0.0 -> 0.0
    return _digest(salt, context + "|theta", [round(float(t) * 1e9) for t in th])


@dataclass(frozen=True)
class EntryDigests:
    """One digest per entry of an expected array (shape ``offsets.shape``)."""

    salt: bytes
    context: str
    q: float
    offsets: np.ndarray
    digests: tuple[str, ...]

    @property
    def shape(self) -> tuple[int, ...]:
        return self.offsets.shape

    def ok_at(self, index: Sequence[tuple[int, ...]], values) -> np.ndarray:
        """Whether ``values[k]`` lies in the bin of the expected entry ``index[k]``."""
        values = np.asarray(values, dtype=float).ravel()
        flat = [int(np.ravel_multi_index(ix, self.shape)) for ix in index]
        if values.size != len(flat):
            raise ValueError(f"{values.size} values for {len(flat)} entries")
        out = np.zeros(len(flat), dtype=bool)
        for j, (f, v) in enumerate(zip(flat, values)):
            k = _bins(np.array([v]), self.offsets.ravel()[f:f + 1], self.q)
            out[j] = k is not None and _digest(self.salt, f"{self.context}|{f}", [k[0]]) == self.digests[f]
        return out

    def entries_ok(self, y) -> np.ndarray:
        """Per entry of ``y`` (of :attr:`shape`): whether it lies in the expected entry's bin."""
        y = np.asarray(y, dtype=float)
        if y.shape != self.shape:
            raise ValueError(f"shape {y.shape} is not the expected {self.shape}")
        index = [np.unravel_index(f, self.shape) for f in range(y.size)]
        return self.ok_at(index, y.ravel()).reshape(self.shape)

    @classmethod
    def make(cls, salt: bytes, context: str, q: float, x: np.ndarray) -> "EntryDigests":
        x = np.asarray(x, dtype=float)
        offsets = _offsets(salt, context, q, x)
        k = _bins(x, offsets, q)
        digests = tuple(_digest(salt, f"{context}|{f}", [b]) for f, b in enumerate(k.ravel()))
        return cls(salt, context, q, offsets, digests)

    def to_json(self) -> dict:
        return {"offsets": self.offsets.tolist(), "digests": list(self.digests)}

    @classmethod
    def from_json(cls, salt: bytes, context: str, q: float, d: dict) -> "EntryDigests":
        offsets = np.array(d["offsets"], dtype=float)
        digests = tuple(str(s) for s in d["digests"])
        if len(digests) != offsets.size:
            raise ValueError(f"expected data {context}: {len(digests)} digests for {offsets.size} entries")
        return cls(salt, context, q, offsets, digests)


@dataclass(frozen=True)
class WholeDigest:
    """One digest of a whole expected array (a known mistake's result, a direction)."""

    salt: bytes
    context: str
    q: float
    offsets: np.ndarray
    digest: str

    def matches(self, y) -> bool:
        y = np.asarray(y, dtype=float)
        if y.shape != self.offsets.shape:
            return False
        k = _bins(y, self.offsets, self.q)
        return k is not None and _digest(self.salt, self.context, k.ravel()) == self.digest

    @classmethod
    def make(cls, salt: bytes, context: str, q: float, x: np.ndarray) -> "WholeDigest":
        x = np.asarray(x, dtype=float)
        offsets = _offsets(salt, context, q, x)
        return cls(salt, context, q, offsets, _digest(salt, context, _bins(x, offsets, q).ravel()))

    def to_json(self) -> dict:
        return {"offsets": self.offsets.tolist(), "digest": self.digest}

    @classmethod
    def from_json(cls, salt: bytes, context: str, q: float, d: dict) -> "WholeDigest":
        return cls(salt, context, q, np.array(d["offsets"], dtype=float), str(d["digest"]))


def _offsets(salt: bytes, context: str, q: float, x: np.ndarray) -> np.ndarray:
    """Offsets in ``[0, q)`` that put each ``x`` at ``u q`` inside its bin, ``u`` in ``[1/4, 3/4]``
    drawn reproducibly from the salt (a rebuild with the same salt gives the same file)."""
    seed = int.from_bytes(hashlib.sha256(salt + b"|offsets|" + context.encode()).digest()[:8], "little")
    u = np.random.default_rng(seed).uniform(0.25, 0.75, np.shape(x))
    return np.mod(np.asarray(x, dtype=float) - u * q, q)


# --------------------------------------------------------------------------- answers of one case

class DigestAnswer:
    """The expected result of one case as digests (a student's labkit): per entry, and per
    known mistake. The same questions as :class:`labkit.grading.problems.ValueAnswer` answers
    with the reference at hand."""

    value = None

    def __init__(self, entries: EntryDigests, mistakes: list[tuple[str, str, WholeDigest]]):
        self.entries, self.mistakes = entries, mistakes

    @property
    def shape(self):
        return self.entries.shape

    def entries_ok(self, got: np.ndarray) -> np.ndarray:
        return self.entries.entries_ok(got)

    def explains(self, got: np.ndarray) -> list[str]:
        return [key for key, _, sig in self.mistakes if sig.matches(got)]

    def advice(self, key: str) -> str:
        return next(a for k, a, _ in self.mistakes if k == key)


class DigestScrews:
    """A screw table's answer as digests: per entry of ``M`` and ``S_list``, and the direction
    of each v (the questions of :class:`labkit.grading.problems.ValueScrews`)."""

    def __init__(self, M: EntryDigests, S: EntryDigests, vdir: list[WholeDigest | None]):
        self.M, self.S, self.vdir = M, S, vdir

    def m_rotation_is(self, R) -> bool:
        return bool(self.M.ok_at([(r, c) for r in range(3) for c in range(3)], np.asarray(R)).all())

    def m_position_is(self, p) -> bool:
        return bool(self.M.ok_at([(r, 3) for r in range(3)], p).all())

    def omega_is(self, i: int, w) -> bool:
        return bool(self.S.ok_at([(r, i) for r in range(3)], w).all())

    def v_is(self, i: int, v) -> bool:
        return bool(self.S.ok_at([(r, i) for r in range(3, 6)], v).all())

    def v_direction_is(self, i: int, u) -> bool | None:
        return None if self.vdir[i] is None else self.vdir[i].matches(u)
