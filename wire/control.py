"""Run control in the world process: pause, resume, step, SPEED, faults injected live.

The world is the one authority for virtual time (README, *Synchronisation*), so run control is a
gate at the top of its quantum loop: `gate(t)` runs before quantum [t, t + q) is stepped. The
launcher writes one JSON command per line into a pipe (`--fd=control=N`); the gate reads what is
there without waiting, and while paused waits on the pipe alone (the other processes wait for the
world, and the controller stops where its inputs run out). Commands:

  {"cmd": "pause"} {"cmd": "resume"} {"cmd": "step", "quanta": n} {"cmd": "speed", "speed": k}
  {"cmd": "fault", "wire": w, "kind": k, ...keys of a fault table}   {"cmd": "fault-off", "id": i}

A live fault is put on a wire the world owns (LIVE_WIRES) and starts at T + 0.5 ms, where T is a
quantum boundary no process has reached: the later of the boundary t the gate stands at and, for
every other process, the boundary after the quantum its progress slot says it is in (the
controller runs ahead of the world; a board may be inside a quantum). The world has computed
nothing at or after t (a ping of a quantum it has stepped, answered later, is answered at that
quantum's end), and only the world reads these wires, so the fault acts the same whether it
was there from the start or not. The world looks
at its faults on whole milliseconds (each encoder millisecond, the motor drive at the quantum's
start, pings at quantum ends), so half a millisecond lies strictly between two looks, and a fault
file holding `start = T + 0.0005` gives the same looks the same answers: the run replays exactly
with FAULTS=<run>/faults.toml, the file the gate rewrites at each live fault (the run's own
FAULTS file first, then each live fault with its start and, once switched off, its duration,
chosen the same way and at least a quantum).
"""
from __future__ import annotations

import json
import math
import os
import select
import time
from pathlib import Path

from wire.config import ConfigError, SPEED_MAX, SPEED_MIN
from wire import progress as progress_slots
from wire.faults import KINDS, _check
from wire.sched import MS, S

LIVE_WIRES = ("sonar-echo", "motor-left", "motor-right", "encoder-left", "encoder-right")
LIVE_OFFSET_NS = MS // 2         # a live fault starts half a millisecond into the quantum
FAULTS_FILE = "faults.toml"
PAUSED_PUBLISH_S = 0.25          # the page hears from a paused world this often


def check_command(cmd) -> dict:
    """A control command as the launcher accepts it from the page or the command line, or
    ConfigError with one line (the world sees only commands that passed here)."""
    if not isinstance(cmd, dict) or not isinstance(cmd.get("cmd"), str):
        raise ConfigError('a command is a JSON object with "cmd"')
    what = cmd["cmd"]
    if what in ("pause", "resume"):
        return {"cmd": what}
    if what == "step":
        n = cmd.get("quanta", 1)
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 100_000:
            raise ConfigError("step: quanta must be an integer in 1..100000")
        return {"cmd": "step", "quanta": n}
    if what == "speed":
        k = cmd.get("speed")
        if isinstance(k, bool) or not isinstance(k, (int, float)) or not math.isfinite(k) or \
                not (k == 0 or SPEED_MIN <= k <= SPEED_MAX):
            raise ConfigError(f"speed: 0 (as fast as possible) or {SPEED_MIN:g}..{SPEED_MAX:g}")
        return {"cmd": "speed", "speed": float(k)}
    if what == "fault":
        table = {k: v for k, v in cmd.items() if k != "cmd"}
        if table.get("wire") not in LIVE_WIRES:
            raise ConfigError(f"fault: live faults act on {', '.join(LIVE_WIRES)}")
        for key in ("id", "start", "duration"):
            if key in table:
                raise ConfigError(f"fault: `{key}` is chosen by the run (its virtual time)")
        _check("fault", {"id": "live", **table})          # kinds, ranges: as a fault file's
        return {"cmd": "fault", **table}
    if what == "fault-off":
        if not isinstance(cmd.get("id"), str):
            raise ConfigError('fault-off: "id" of a live fault')
        return {"cmd": "fault-off", "id": cmd["id"]}
    raise ConfigError(f"unknown command {what[:40]!r} (pause, resume, step, speed, fault, fault-off)")


class ControlledPacer:
    """The world's Pacer with a schedule that can restart: after a pause or a change of SPEED the
    run is paced from where it stands, not caught up. `wall0` moves past each pause, so the loop's
    wall time (quanta_rtf in the summary) counts running time only."""

    def __init__(self, speed: float):
        self.speed = speed
        self.wall0 = time.monotonic()
        self.anchor = (0, self.wall0)        # (virtual ns, wall s) the schedule counts from

    def rebase(self, t_ns: int) -> None:
        self.anchor = (t_ns, time.monotonic())

    def wait(self, t_ns: int) -> None:
        if self.speed > 0:
            t0, w0 = self.anchor
            ahead = (t_ns - t0) / S / self.speed - (time.monotonic() - w0)
            if ahead > 0:
                time.sleep(ahead)

    def rtf(self, t_ns: int) -> float:
        return (t_ns / S) / max(1e-9, time.monotonic() - self.wall0)


class WorldControl:
    def __init__(self, fd: int, cfg, host, out: Path, progress, slots: Path | None = None):
        self.fd, self.host, self.out, self.progress = fd, host, out, progress
        self.slots, self.q = slots, cfg.quantum_ns         # the processes' progress slots
        os.set_blocking(fd, False)
        self.buf = b""
        self.paused, self.steps = cfg.paused, 0
        self.pacer = ControlledPacer(cfg.speed)
        self.base = Path(cfg.faults).read_text() if cfg.faults else ""
        self.taken = {f.id for lfs in host.faults.live.values() for lf in lfs for f in [lf.fault]}
        self.live: list = []                 # the Faults injected live, in order
        self.t = 0

    def state(self) -> dict:
        return {"paused": self.paused and not self.steps, "speed": self.pacer.speed,
                "faults": [{"id": f.id, "wire": f.wire, "kind": f.kind, "start": f.start,
                            "on": f.duration is None} for f in self.live]}

    def gate(self, t: int) -> None:
        """Before quantum t: apply the commands waiting, then hold while paused (a step lets
        its quanta through one by one)."""
        self.t = t
        self._read(0)
        if self.steps:
            self.steps -= 1
            return
        if not self.paused:
            return
        pause_wall = time.monotonic()
        self.progress.waiting("paused")
        while self.paused and not self.steps:
            getattr(self.progress, "publish", lambda _t: None)(t)
            self._read(PAUSED_PUBLISH_S)
        self.pacer.wall0 += time.monotonic() - pause_wall
        self.pacer.rebase(t)
        self.progress.waiting("")
        if self.steps:
            self.steps -= 1

    def _read(self, timeout: float) -> None:
        if timeout and not select.select([self.fd], [], [], timeout)[0]:
            return
        try:
            chunk = os.read(self.fd, 65536)
        except BlockingIOError:
            return
        if not chunk:                       # the launcher is gone: run on, unpaused
            self.paused, self.steps = False, 0
            return
        self.buf += chunk
        *lines, self.buf = self.buf.split(b"\n")
        for line in lines:
            try:
                self._apply(json.loads(line))
            except (ValueError, ConfigError, KeyError, TypeError):
                pass                        # the launcher checked it; a broken line is ignored

    def _apply(self, cmd: dict) -> None:
        what = cmd["cmd"]
        if what == "pause":
            self.paused, self.steps = True, 0
        elif what == "resume":
            self.paused, self.steps = False, 0
        elif what == "step":                # steps asked for in a row add up
            self.paused, self.steps = True, self.steps + int(cmd["quanta"])
        elif what == "speed":
            self.pacer.speed = float(cmd["speed"])
            self.pacer.rebase(self.t)
        elif what == "fault":
            self._inject(cmd)
        elif what == "fault-off":
            self._switch_off(cmd["id"])

    def _inject(self, cmd: dict) -> None:
        table = {k: v for k, v in cmd.items() if k != "cmd"}
        if table.get("wire") not in LIVE_WIRES or table.get("kind") not in KINDS[table["wire"]]:
            return
        n = len(self.live) + 1
        while f"live-{n}" in self.taken:
            n += 1
        start = (self.unreached() + LIVE_OFFSET_NS) / S
        fault = _check("live fault", {"id": f"live-{n}", **table, "start": start})
        fault.given = set(table) - {"wire", "kind"}          # the keys its file entry names
        self.taken.add(fault.id)
        self.live.append(fault)
        self.host.add_fault(fault)
        self._write()

    def _switch_off(self, fid: str) -> None:
        for f in self.live:
            if f.id == fid and f.duration is None:
                end = max(self.unreached() + LIVE_OFFSET_NS, f.start_ns + self.q)
                f.duration = round(end / S - f.start, 9)
                f.end_ns = int(round((f.start + f.duration) * S))     # as the file will load it
                self._write()

    def unreached(self) -> int:
        """The first quantum boundary no process has reached (see the module's doc)."""
        t = self.t
        if self.slots is None:
            return t
        try:
            slots = progress_slots.read(self.slots)
        except (OSError, ValueError):
            return t
        for name, slot in slots.items():
            if name != "world":
                at = int(round(slot["t"] * S))
                t = max(t, (at // self.q + 1) * self.q)      # the end of the quantum it is in
        return t

    def _write(self) -> None:
        """<run>/faults.toml: the run's FAULTS file, then every live fault (FAULTS= replays it)."""
        lines = [self.base.rstrip("\n"), ""] if self.base else []
        lines.append("# Injected live (wire/control.py): each starts and ends 0.5 ms after the first "
                     "quantum boundary no process had reached.")
        for f in self.live:
            lines += ["[[fault]]", f"id = {json.dumps(f.id)}", f"wire = {json.dumps(f.wire)}",
                      f"kind = {json.dumps(f.kind)}"]
            for key in ("rate", "bit", "value", "length", "range_m", "percent"):
                if key in f.given:
                    lines.append(f"{key} = {getattr(f, key)!r}")
            lines.append(f"start = {f.start!r}")
            if f.duration is not None:
                lines.append(f"duration = {f.duration!r}")
            lines.append("")
        tmp = self.out / (FAULTS_FILE + ".tmp")
        tmp.write_text("\n".join(lines))
        os.replace(tmp, self.out / FAULTS_FILE)

