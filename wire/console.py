"""The launcher's progress line: virtual time against the mission's limit, %, ETA, real-time factor.

Read from the world's progress slot (wire/progress.py), so it costs the run nothing. On a terminal
it is one line redrawn every second from the first; otherwise (a log, CI) a plain line every
PLAIN_PERIOD_S. `notice` prints a line of its own (e.g. while the run's files are written).
`survive_closed_output` keeps a process going when the reader of its stdout or stderr has gone.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from wire import progress

PLAIN_PERIOD_S = 5.0


def clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"


class ConsoleProgress:
    def __init__(self, slots: Path, limit_s: float, stream=None, tty: bool | None = None):
        self.slots, self.limit_s = slots, limit_s
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.period = 1.0 if self.tty else PLAIN_PERIOD_S
        self.wall0 = time.monotonic()
        self.next_at = self.wall0 + 1.0          # the first line after the first second
        self.drawn = False

    def line(self, t: float, waiting: str, elapsed: float) -> str:
        pct = 100.0 * t / self.limit_s if self.limit_s else 0.0
        rtf = t / elapsed if elapsed > 0 else 0.0
        # before 1 % of the run the rate is mostly start-up (a map run's first line at t = 0.03 s
        # said "ETA 26:20:11"): no ETA until the rate means something
        eta = (self.limit_s - t) / rtf if rtf > 0 and t >= 0.01 * self.limit_s else None
        state = "   paused" if waiting == "paused" else ""
        return (f"  t = {t:7.1f} / {self.limit_s:g} s virtual ({pct:5.1f} %)   "
                f"ETA {clock(eta) if eta is not None else '--:--'}   {rtf:6.1f}x real time{state}")

    def tick(self) -> None:
        now = time.monotonic()
        if now < self.next_at:
            return
        self.next_at = now + self.period
        try:
            world = progress.read(self.slots)["world"]
        except (OSError, ValueError):
            return
        text = self.line(world["t"], world["waiting"], now - self.wall0)
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        self.drawn = True

    def notice(self, text: str) -> None:
        if self.drawn and self.tty:
            self.stream.write("\n")
        self.drawn = False
        self.stream.write(f"  {text}\n")
        self.stream.flush()


class _Survivor:
    """A text stream whose reader may go away (`make sim | head -1`): at the first write that
    fails with EPIPE its descriptor becomes /dev/null, so what follows is dropped, not raised."""

    def __init__(self, stream):
        self._stream = stream

    def _guard(self, call, *args):
        try:
            return call(*args)
        except BrokenPipeError:
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, self._stream.fileno())
            os.close(null)
            try:
                return call(*args)
            except BrokenPipeError:   # the text buffer still held the lost bytes: it is empty now
                return None

    def write(self, text):
        return self._guard(self._stream.write, text)

    def flush(self):
        return self._guard(self._stream.flush)

    def __getattr__(self, name):
        return getattr(self._stream, name)


def survive_closed_output() -> None:
    """stdout and stderr of this process survive a reader that closed them (a run then goes on
    and keeps its record; only the lines are lost)."""
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is not None and not isinstance(stream, _Survivor):
            setattr(sys, name, _Survivor(stream))
