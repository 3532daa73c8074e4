"""The launcher's watchdog: a run whose processes have all stopped advancing ends as a failure.

It reads the processes' progress slots (wire/progress.py) about once a second. When no process
has taken a step for `limit_s` of wall time, it names each one with its virtual time and what it
waits for, and whether the OS has it stopped (SIGSTOP) or gone, so the run ends with outcome
`failure` and that reason instead of hanging. The wall clock is read here only; it never changes
what a run does, only whether a stuck run is ended. A gap of LAUNCHER_GAP_S between two checks
means the launcher was not running either (the whole run stopped: Ctrl-Z, SIGSTOP to the group,
a suspended machine): the window starts again, so no process is blamed for the pause.
"""
from __future__ import annotations

import time
from pathlib import Path

from wire import progress

DEFAULT_LIMIT_S = 30.0
LAUNCHER_GAP_S = 5.0      # the launcher checks each second; a longer gap: it was stopped itself


def limit_for(speed: float, quantum_ns: int, limit_s: float = DEFAULT_LIMIT_S) -> float:
    """A paced run takes quantum / speed of wall time per quantum: allow ten of them at least."""
    if speed > 0:
        return max(limit_s, 10 * quantum_ns / 1e9 / speed)
    return limit_s


def os_state(pid: int | None) -> str:
    """'stopped', 'zombie', 'gone' or '' (running or sleeping) from /proc/<pid>/stat."""
    if pid is None:
        return "gone"
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return "gone"
    state = stat.rsplit(")", 1)[1].split()[0]
    return {"T": "stopped", "t": "stopped", "Z": "zombie", "X": "gone"}.get(state, "")


class Watchdog:
    def __init__(self, path: Path, limit_s: float, clock=time.monotonic):
        self.path, self.limit_s, self.clock = path, limit_s, clock
        self.beats = None
        self.since = self.checked = clock()
        self.last: dict[str, dict] = {}

    def check(self, pids: dict[str, int | None]) -> str | None:
        """None while some process advances; else the reason the run is stuck."""
        try:
            self.last = progress.read(self.path)
        except (OSError, ValueError):
            return None
        beats = tuple(slot["beats"] for slot in self.last.values())
        now = self.clock()
        gap, self.checked = now - self.checked, now
        if gap > LAUNCHER_GAP_S:                  # the launcher itself was stopped
            self.beats, self.since = beats, now
            return None
        if self.last.get("world", {}).get("waiting") == "paused":   # held by run control
            self.beats, self.since = beats, now
            return None
        if beats != self.beats:
            self.beats, self.since = beats, now
            return None
        if now - self.since < self.limit_s:
            return None
        return self.describe(pids)

    def describe(self, pids: dict[str, int | None]) -> str:
        parts = []
        for name, slot in self.last.items():
            state = os_state(pids.get(name))
            what = "stopped by a signal (SIGSTOP?)" if state == "stopped" else \
                state or (f"waiting for {slot['waiting']}" if slot["waiting"] else "running")
            parts.append(f"{name} at {slot['t']:.3f} s {what}")
        stuck = [name for name in self.last if os_state(pids.get(name)) == "stopped"]
        head = f"{', '.join(stuck)} stopped; " if stuck else ""
        return f"watchdog: no process advanced for {self.limit_s:.0f} s of wall time: {head}" + "; ".join(parts)

    def virtual_s(self, name: str) -> float:
        """The last virtual time the process reported (0 if never)."""
        return self.last.get(name, {}).get("t", 0.0)
