"""Progress of a command that works through the class one student at a time.

In a terminal (stdout and stderr both a TTY) it is tqdm's live bar on stderr: the count,
the rate and the time left, the last student in the bar's postfix. Anywhere else (a pipe,
a log file, a scheduler's job) it is one line per finished student on stdout, flushed at
once, so a log read while the run goes says how far it got::

    [3/40] s003  27/30  6.4 s
    [4/40] s004  not graded: checksum mismatch: ...

``mode`` picks either one explicitly (``"bar"``, ``"lines"``), or nothing (``"off"``);
``"auto"`` (the default) picks by the streams.
"""

from __future__ import annotations

import sys

__all__ = ["Progress", "live"]

MODES = ("auto", "bar", "lines", "off")


def live(out=None, err=None) -> bool:
    """Whether stdout and stderr are both a terminal (where a live bar can be seen)."""
    streams = (out or sys.stdout, err or sys.stderr)
    return all(callable(getattr(s, "isatty", None)) and s.isatty() for s in streams)


class Progress:
    """``total`` students to go through (``desc`` names the work); :meth:`step` after each."""

    def __init__(self, total: int, desc: str, mode: str | bool = "auto", unit: str = "student", out=None):
        if mode is True:
            mode = "auto"
        elif mode is False:
            mode = "off"
        if mode not in MODES:
            raise ValueError(f"progress mode {mode!r}: expected one of {', '.join(MODES)}")
        if mode == "auto":
            mode = "bar" if live() else "lines"
        self.mode, self.total, self.done = mode, total, 0
        self._out = out
        self._bar = None
        if mode == "bar":
            from tqdm.auto import tqdm  # heavy for the reading commands: tqdm.auto loads asyncio (40 ms)

            self._bar = tqdm(total=total, desc=desc, unit=unit)

    def step(self, student: str, what: str, short: str | None = None) -> None:
        """One more student finished: ``what`` happened (the line's text after the name);
        ``short`` is the bar's postfix (default: ``what``)."""
        self.done += 1
        if self._bar is not None:
            self._bar.set_postfix_str(f"{student} {short if short is not None else what}")
            self._bar.update()
        elif self.mode == "lines":
            print(f"[{self.done}/{self.total}] {student}  {what}", file=self._out or sys.stdout,
                  flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
