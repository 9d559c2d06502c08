"""Plain data between the judge and the student's process: the only things that cross.

A value crosses as JSON with a few tagged forms, and is rebuilt on the other side from
Python's own types only, so nothing the student's code made (a class, a method, an
overridden ``__eq__``) ever runs in the judge:

========================  ===============================================================
crosses                   as
========================  ===============================================================
None, bool, int, str      themselves (an int or str subclass crosses as its base value)
float                     itself, or ``{"$f": "nan" | "inf" | "-inf"}``
complex                   ``{"$c": [re, im]}``
bytes                     ``{"$b": base64}``
list / tuple              a JSON list / ``{"$t": [...]}`` (subclasses: their items)
dict                      ``{"$d": [[key, value], ...]}`` (keys: any plain value)
set / frozenset           ``{"$set": [...]}`` / ``{"$fset": [...]}``
numpy array (numbers)     ``{"$a": dtype, "shape": [...], "data": base64}``
numpy scalar              ``{"$n": dtype, "data": base64}``
a student's object        ``{"$ref": handle, "type": name, "callable": bool}`` (a handle
                          into the student's process: see :mod:`labkit.grading.capability.link`)
an exception              ``{"$exc": builtin name, "msg": text}`` (a builtin exception class
                          or the nearest builtin base of the student's own class)
========================  ===============================================================

Messages travel framed (8-byte length, then the JSON) over pipes; :func:`read_frame`
refuses a frame longer than its cap *before* reading it, so a huge answer costs the reader
nothing. Limits on depth and size hold while encoding and decoding. Standard library and
numpy only: the student's process imports this module too.
"""

from __future__ import annotations

import base64
import builtins
import json
import math
import os
import select
import struct
import time

import numpy as np

__all__ = ["encode", "decode", "write_frame", "read_frame", "Ref", "CannotCross", "WireError", "Timeout",
           "MAX_DEPTH", "MAX_ITEMS", "BUILTIN_ERRORS", "exception_to_wire", "exception_from_wire"]

#: Deepest nesting that crosses (lists in lists ...).
MAX_DEPTH = 64
#: Most items (list entries, dict pairs, ...; an array is one) in one message.
MAX_ITEMS = 1_000_000
_HEADER = struct.Struct(">Q")
#: numpy dtypes of arrays that cross: booleans, integers, floats, complex numbers.
_ARRAY_KINDS = "biufc"
#: Exception classes that cross by name.
BUILTIN_ERRORS = {n: v for n, v in vars(builtins).items() if isinstance(v, type) and issubclass(v, BaseException)
                  and not issubclass(v, BaseExceptionGroup)}


class CannotCross(TypeError):
    """A value that is not plain data (a file, a class instance, a function of the judge)."""


class WireError(ValueError):
    """A message that is not what the protocol allows (too big, too deep, malformed)."""


class Ref:
    """A handle to an object that stays in the student's process (only its handle crosses)."""

    __slots__ = ("handle", "type_name", "is_callable")

    def __init__(self, handle: int, type_name: str = "object", is_callable: bool = False):
        self.handle, self.type_name, self.is_callable = int(handle), str(type_name)[:80], bool(is_callable)

    def __repr__(self) -> str:
        return f"<{self.type_name} in the student's process>"


def _describe(value) -> str:
    t = type(value)
    return f"{t.__module__}.{t.__qualname__}" if t.__module__ not in ("builtins", None) else t.__qualname__


def encode(value, to_ref=None) -> bytes:
    """``value`` as one JSON message (bytes). ``to_ref(obj) -> Ref | None``: how an object that
    is not plain data crosses (the student's side hands out handles); without it, or when it
    returns None, :class:`CannotCross` names the value's type."""
    count = [0]

    def enc(v, depth):
        if depth > MAX_DEPTH:
            raise CannotCross(f"nested more than {MAX_DEPTH} levels deep")
        count[0] += 1
        if count[0] > MAX_ITEMS:
            raise CannotCross(f"more than {MAX_ITEMS} items")
        t = type(v)
        if v is None or t is bool:
            return v
        if isinstance(v, Ref):
            return {"$ref": v.handle, "type": v.type_name, "callable": v.is_callable}
        if isinstance(v, BaseException):
            return exception_to_wire(v)
        if isinstance(v, (np.ndarray, np.generic)) and v.dtype.kind in _ARRAY_KINDS:
            a = np.ascontiguousarray(v)  # one item however large: its bytes count against the frame's cap
            data = base64.b64encode(a.tobytes()).decode()
            if isinstance(v, np.generic):
                return {"$n": a.dtype.str, "data": data}
            return {"$a": a.dtype.str, "shape": list(a.shape), "data": data}
        # Subclasses of the plain types cross as their base value, read with the base type's
        # own methods (an overridden __iter__, __str__ or __eq__ is never asked).
        if isinstance(v, int) and not isinstance(v, bool):
            return int.__index__(v)
        if isinstance(v, float):
            f = float.__float__(v)
            return f if math.isfinite(f) else {"$f": repr(f)}
        if isinstance(v, complex):
            c = complex.__complex__(v) if t is not complex else v
            return {"$c": [enc(c.real, depth + 1), enc(c.imag, depth + 1)]}
        if isinstance(v, str):
            return str.__str__(v)
        if isinstance(v, (bytes, bytearray)):
            return {"$b": base64.b64encode(bytes(v)).decode()}
        if isinstance(v, list):
            return [enc(x, depth + 1) for x in list.__iter__(v)]
        if isinstance(v, tuple):
            return {"$t": [enc(x, depth + 1) for x in tuple.__iter__(v)]}
        if isinstance(v, dict):
            return {"$d": [[enc(k, depth + 1), enc(x, depth + 1)] for k, x in dict.items(v)]}
        if isinstance(v, frozenset):
            return {"$fset": [enc(x, depth + 1) for x in frozenset.__iter__(v)]}
        if isinstance(v, set):
            return {"$set": [enc(x, depth + 1) for x in set.__iter__(v)]}
        ref = to_ref(v) if to_ref is not None else None
        if ref is None:
            raise CannotCross(f"a {_describe(v)} is not plain data")
        return enc(ref, depth)

    return json.dumps(enc(value, 0), allow_nan=False, separators=(",", ":")).encode()


def decode(data: bytes, from_ref=None):
    """The value of one message, built from Python's own types (and numpy arrays).
    ``from_ref(Ref) -> object``: what a handle becomes on this side (default: the :class:`Ref`).
    :class:`WireError` for anything the protocol does not allow."""
    try:
        raw = json.loads(data)
    except (ValueError, RecursionError) as exc:
        raise WireError(f"not a message: {exc}") from None
    count = [0]

    def dec(v, depth):
        if depth > MAX_DEPTH:
            raise WireError("nested too deep")
        count[0] += 1
        if count[0] > MAX_ITEMS:
            raise WireError("too many items")
        if v is None or isinstance(v, (bool, int, str)):
            return v
        if isinstance(v, float):
            return v
        if isinstance(v, list):
            return [dec(x, depth + 1) for x in v]
        if not isinstance(v, dict) or len(v) < 1:
            raise WireError("malformed value")
        tag = next(iter(v))
        body = v[tag]
        if tag == "$t" and isinstance(body, list):
            return tuple(dec(x, depth + 1) for x in body)
        if tag == "$d" and isinstance(body, list):
            out = {}
            for pair in body:
                if not (isinstance(pair, list) and len(pair) == 2):
                    raise WireError("malformed dict")
                key = dec(pair[0], depth + 1)
                try:
                    out[key] = dec(pair[1], depth + 1)
                except TypeError:
                    raise WireError("a dict key that is not hashable") from None
            return out
        if tag in ("$set", "$fset") and isinstance(body, list):
            try:
                items = (dec(x, depth + 1) for x in body)
                return set(items) if tag == "$set" else frozenset(items)
            except TypeError:
                raise WireError("a set item that is not hashable") from None
        if tag == "$f" and body in ("nan", "inf", "-inf"):
            return float(body)
        if tag == "$c" and isinstance(body, list) and len(body) == 2:
            re_, im = (dec(x, depth + 1) for x in body)
            if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (re_, im)):
                raise WireError("malformed complex")
            return complex(re_, im)
        if tag == "$b" and isinstance(body, str):
            return _b64(body)
        if tag in ("$a", "$n"):
            return _array(v, tag)
        if tag == "$ref" and isinstance(body, int) and not isinstance(body, bool):
            ref = Ref(body, v.get("type", "object") if isinstance(v.get("type"), str) else "object",
                      v.get("callable") is True)
            return from_ref(ref) if from_ref is not None else ref
        if tag == "$exc":
            return exception_from_wire(v)
        raise WireError(f"unknown tag {str(tag)[:20]!r}")

    return dec(raw, 0)


def _b64(text: str) -> bytes:
    try:
        return base64.b64decode(text, validate=True)
    except ValueError:
        raise WireError("malformed bytes") from None


def _array(v: dict, tag: str):
    try:
        dtype = np.dtype(v[tag])
    except (TypeError, ValueError):
        raise WireError("malformed dtype") from None
    if dtype.kind not in _ARRAY_KINDS or dtype.hasobject:
        raise WireError("an array of something other than numbers")
    data = _b64(v.get("data", "") if isinstance(v.get("data"), str) else "")
    shape = v.get("shape", []) if tag == "$a" else []
    if not (isinstance(shape, list) and all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s
                                            for s in shape)) or len(shape) > 32:
        raise WireError("malformed shape")
    size = math.prod(shape)
    if len(data) != size * dtype.itemsize:
        raise WireError("array data does not match its shape")
    a = np.frombuffer(data, dtype=dtype).reshape(shape).copy()
    return a[()] if tag == "$n" else a


def exception_to_wire(exc: BaseException) -> dict:
    """An exception as its builtin class (or the nearest builtin base of its own class) and message."""
    name = "Exception"
    for cls in type(exc).__mro__:
        if BUILTIN_ERRORS.get(cls.__name__) is cls:
            name = cls.__name__
            break
    try:
        msg = str(exc)  # in the student's process: its own __str__ may run
    except Exception:  # noqa: BLE001 - a student's __str__ may raise anything
        msg = ""
    if not isinstance(msg, str):
        msg = ""
    return {"$exc": name, "msg": str.__str__(msg)[:4000], "type": type(exc).__qualname__[:80]}


def exception_from_wire(v: dict) -> BaseException:
    """The builtin exception a wire form names (``Exception`` for an unknown name)."""
    cls = BUILTIN_ERRORS.get(v.get("$exc") if isinstance(v.get("$exc"), str) else "", Exception)
    if cls in (SystemExit, KeyboardInterrupt, GeneratorExit) or not issubclass(cls, Exception):
        cls = Exception  # never ends the judge
    msg = v.get("msg") if isinstance(v.get("msg"), str) else ""
    try:
        exc = cls(msg)
    except TypeError:  # classes whose constructor wants more (UnicodeDecodeError, ...)
        exc = Exception(msg)
    own = v.get("type")
    if isinstance(own, str) and own != cls.__name__:
        exc.add_note(f"(raised as {own[:80]}, a class of the student's code)")
    return exc


def write_frame(fd: int, data: bytes) -> None:
    """Write one framed message to the file descriptor ``fd`` (blocking until all is written)."""
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


class Timeout(WireError):
    """No whole message arrived before the deadline."""


def read_frame(fd: int, cap: int, deadline: float | None = None) -> bytes:
    """Read one framed message from ``fd``; :class:`WireError` when the other side closed the
    channel, or announces more than ``cap`` bytes (nothing of it is then read);
    :class:`Timeout` when ``deadline`` (a ``time.monotonic()`` value) passes first."""
    head = _read_exactly(fd, _HEADER.size, deadline)
    (size,) = _HEADER.unpack(head)
    if size > cap:
        raise WireError(f"a message of {size} bytes, over the limit of {cap}")
    return _read_exactly(fd, size, deadline)


def _read_exactly(fd: int, n: int, deadline: float | None = None) -> bytes:
    parts, left = [], n
    while left:
        if deadline is not None:
            wait = deadline - time.monotonic()
            if wait <= 0 or not select.select([fd], [], [], wait)[0]:
                raise Timeout("no answer in time")
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            raise WireError("the channel closed")
        parts.append(chunk)
        left -= len(chunk)
    return b"".join(parts)
