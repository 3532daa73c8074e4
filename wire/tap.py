"""Taps: what the world and the controller show the live page (`VIEW=1`), never waiting for it.

A tapped process sends a small JSON datagram to the launcher's view hub (`.parts/view.sock`,
AF_UNIX SOCK_DGRAM) at most every PERIOD_S of wall time: the world its pose, contacts, counters
and control state; the controller its blackboard (distance[], the *_behaviour_active flags, the
node table), its bus and packet counts, and the events it reported since the last datagram.
Sends are non-blocking: when the hub is slow or gone the datagram is dropped and counted, so the
run never waits for the page. A tap only reads its host; it changes nothing a trace records.
Without VIEW no tap exists (`wire.proc` wraps the progress slot only when asked), so a run
without VIEW pays nothing.
"""
from __future__ import annotations

import json
import socket
import time

PERIOD_S = 0.05            # at most 20 datagrams a second per process: what a screen shows
MAX_EVENTS = 100           # events per datagram (the rest are counted as skipped)
MAX_DATAGRAM = 60_000      # well under the default AF_UNIX datagram limit (~208 KiB)


class Tap:
    """The sending end: decimated, non-blocking, dropping what the hub cannot take."""

    def __init__(self, path: str, period_s: float = PERIOD_S):
        self.path, self.period_s = path, period_s
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.next_at = 0.0
        self.sent = self.dropped = 0

    def due(self) -> bool:
        now = time.monotonic()
        if now < self.next_at:
            return False
        self.next_at = now + self.period_s
        return True

    def send(self, msg: dict) -> None:
        data = json.dumps(msg, separators=(",", ":"), default=str).encode()
        if len(data) > MAX_DATAGRAM:
            msg = {**msg, "events": [], "skipped": len(msg.get("events", ()))}
            data = json.dumps(msg, separators=(",", ":"), default=str).encode()
        try:
            self.sock.sendto(data, self.path)
            self.sent += 1
        except OSError:                  # the hub's queue is full, or no hub: drop it
            self.dropped += 1


class TappedProgress:
    """The process's progress slot (wire/progress.py), also publishing a snapshot when due: the
    loops already call `at(t)` once per quantum, so the hosts need no tap calls of their own."""

    def __init__(self, inner, tap: Tap, snapshot):
        self.inner, self.tap, self.snapshot = inner, tap, snapshot

    def at(self, t_ns: int, what: str | None = None) -> None:
        self.inner.at(t_ns, what)
        if self.tap.due():
            self.tap.send(self.snapshot(t_ns))

    def waiting(self, what: str) -> None:
        self.inner.waiting(what)

    def publish(self, t_ns: int) -> None:
        """A snapshot now, due or not (the world while paused)."""
        self.tap.send(self.snapshot(t_ns))


class _NewEvents:
    """The events a sink gathered since the last call (it keeps them all until the run ends)."""

    def __init__(self, sink):
        self.sink, self.seen = sink, 0

    def __call__(self) -> tuple[list[dict], int]:
        events = self.sink.events
        new = events[self.seen:]
        self.seen = len(events)
        skipped = max(0, len(new) - MAX_EVENTS)
        return new[skipped:], skipped


def world_snapshot(host, control=None):
    new_events = _NewEvents(host.events)

    def snapshot(t_ns: int) -> dict:
        x, y, h = host.world.pose()
        events, skipped = new_events()
        msg = {"src": "world", "t": t_ns / 1e9, "pose": [round(x, 4), round(y, 4),
                                                          round((h + 180.0) % 360.0 - 180.0, 2)],
               "behaviour": host.behaviour, "collisions": host.world.collisions,
               "distance_m": round(host.world.distance_travelled_m, 3), "pings": host.pings,
               "faults": host.faults.counts(), "events": events, "skipped": skipped}
        if control is not None:
            msg["control"] = control.state()
        return msg
    return snapshot


FLAGS = ("obstacle_avoidance", "cruise", "light_following", "edge_following",
         "convex_corner_or_door", "concave_corner", "left_wall_following", "right_wall_following",
         "search_for_wall", "navigation")


FUZZY_STEP_DEG = 5            # the fuzzy sets as the page draws them: every 5th direction


def fuzzy_sets(nav) -> dict | None:
    """The navigator's last decision: Desired, Disallowed and the fused set (Figs. 64-67) over
    the directions -180..180, the defuzzified angles and the steering sent."""
    d = getattr(nav, "last_decision", None)
    if d is None:
        return None
    from controller.fuzzy import DIRECTIONS
    pick = slice(None, None, FUZZY_STEP_DEG)
    return {"directions": DIRECTIONS[pick].tolist(),
            **{k: [round(float(v), 3) for v in getattr(d, k)[pick]] for k in ("desired", "disallowed", "fused")},
            "angles": {k: None if v is None else round(float(v), 2) for k, v in d.angles.items()},
            "target_angle": round(float(d.target_angle), 2), "method": d.method,
            "steer": None if nav.last_steer is None else round(float(nav.last_steer), 2),
            "decisions": nav.decisions}


def controller_snapshot(host):
    new_events = _NewEvents(host.events)

    def snapshot(t_ns: int) -> dict:
        bb = host.bb
        events, skipped = new_events()
        last = host.packets[-1][0] if host.packets else None
        return {"fuzzy": fuzzy_sets(bb.fuzzy_navigator) if bb.fuzzy_navigator else None,
                "src": "controller", "t": t_ns / 1e9, "distance": list(bb.distance[:9]),
                "packet_t": last, "behaviour": bb.active_behaviour,
                "flags": {f: getattr(bb, f"{f}_behaviour_active") for f in FLAGS},
                "nodes": bb.map_nodes(), "current_node": bb.current_node,
                "bus": {"reads": host.bus.reads, "writes": host.bus.writes},
                "packets_accepted": len(host.packets),
                "packets_rejected": host.events.counts.get("packet-rejected", 0),
                "line_bytes": host.line_bytes, "faults": host.faults.counts(),
                "events": events, "skipped": skipped}
    return snapshot


def console_echo(host, stream) -> None:
    """CONSOLE=1: the listing's printf (its {"kind": "console"} events) written to `stream` as it
    happens, after the sink has recorded it (the record is the same with or without the echo).
    A stream that breaks (a closed pipe) ends the echo, never the run."""
    record, alive = host.bb.report, [True]

    def report(event: dict) -> None:
        record(event)
        if event.get("kind") == "console" and alive[0]:
            try:
                stream.write(f"  [{event.get('t', 0.0):9.3f} s] {event.get('text', '')}")
                stream.flush()
            except (OSError, ValueError):
                alive[0] = False
    host.bb.report = report
