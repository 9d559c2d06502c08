"""What the course commands print and write: safe names, one number format, one time format.

Names come from LMS downloads, that is from students: a file name may hold terminal escape
sequences or control characters meant to rewrite the instructor's screen, so every name
is passed through :func:`clean` before it is printed or written into a report.
"""

from __future__ import annotations

import datetime as _dt
import re

import dateutil.parser
import dateutil.tz

__all__ = ["clean", "number", "percent", "format_timestamp", "parse_timestamp", "parse_utc", "short_time",
           "TIMESTAMP_FORMAT"]

#: nbgrader's timestamp.txt format (its exchange writes this; ``nbgrader.utils.parse_utc`` reads it).
TIMESTAMP_FORMAT = "%Y-%m-%d %H:%M:%S.%f UTC"

_ESCAPES = re.compile(
    r"\x1b\[[0-?]*[ -/]*[@-~]"          # CSI sequences: colours, cursor movement, screen clearing
    r"|\x1b\][^\x07\x1b]*(?:\x07|\x1b\\)?"  # OSC sequences: window titles, hyperlinks
    r"|\x1b[@-Z\\-_]"                     # other two-character escapes
)
#: C0 and C1 control characters, DEL, and the bidirectional overrides that reorder a line.
_CONTROLS = re.compile("[\x00-\x1f\x7f-\x9f\u200e\u200f\u202a-\u202e\u2066-\u2069]")


def clean(text: object, limit: int = 200) -> str:
    """``text`` without terminal escapes or control characters, at most ``limit`` characters.

    Each removed character shows as ``?`` so two names that differ only in hidden
    characters still print differently.
    """
    s = _ESCAPES.sub("?", str(text))
    s = _CONTROLS.sub("?", s)
    return s if len(s) <= limit else s[: limit - 1] + "…"


def number(x: float | None) -> str:
    """A score as every export writes it: at most two decimals, no trailing zeros (``27``,
    ``27.5``, ``27.33``); ``""`` for None."""
    if x is None:
        return ""
    text = f"{round(float(x), 2):.2f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def percent(score: float | None, max_score: float | None) -> float | None:
    """``score`` as a percentage of ``max_score`` (None when either is unknown or the maximum is 0)."""
    if score is None or not max_score:
        return None
    return 100.0 * float(score) / float(max_score)


def format_timestamp(ts: _dt.datetime) -> str:
    """``ts`` (naive UTC, or aware) in nbgrader's timestamp.txt format."""
    if ts.tzinfo is not None:
        ts = ts.astimezone(_dt.timezone.utc).replace(tzinfo=None)
    return ts.strftime(TIMESTAMP_FORMAT)


def parse_timestamp(text: str) -> _dt.datetime | None:
    """``text`` in nbgrader's own timestamp format as naive UTC; None when it is in another
    format (then :meth:`labkit.course.course.Course.timestamp` asks nbgrader's parser)."""
    text = text.strip()
    for fmt in (TIMESTAMP_FORMAT, "%Y-%m-%d %H:%M:%S UTC", "%Y-%m-%d %H:%M:%S.%f", "%Y-%m-%d %H:%M:%S"):
        try:
            return _dt.datetime.strptime(text, fmt)
        except ValueError:
            continue
    return None


def parse_utc(text: str) -> _dt.datetime:
    """``text`` (a date, a time and optionally a zone: ``2026-12-01 23:59:00 Europe/Berlin``)
    as naive UTC, read exactly as ``nbgrader.utils.parse_utc`` reads it (without importing
    nbgrader); ValueError when it is no date."""
    parts = text.split(" ")
    if len(parts) == 3:
        try:
            tz = int(parts[2])
        except ValueError:
            tz = dateutil.tz.gettz(parts[2])
        ts = dateutil.parser.parse(" ".join(parts[:2] + ["TZ"]), tzinfos={"TZ": tz})
    else:
        ts = dateutil.parser.parse(text)
    if ts.tzinfo is not None:
        ts = (ts - ts.utcoffset()).replace(tzinfo=None)
    return ts


def short_time(ts: _dt.datetime | None) -> str:
    """``2026-12-01 22:59:58 UTC`` (seconds kept: two uploads a minute apart must not read alike)."""
    return "" if ts is None else ts.strftime("%Y-%m-%d %H:%M:%S UTC")
