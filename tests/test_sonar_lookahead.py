"""The sonar board ticked ahead of the world (wire/hosts/world.py `SonarTicks`): a quantum it ran
beyond the world's last one leaves no trace in its record (events, pin changes, counts).

The board runs in its own process loop (`run_sonar`) on a channel pair; this side plays the world:
it ticks the board for each quantum it has an event in, answers its PINGs with fixed echoes, and
sends STOP naming an earlier quantum than the last one ticked. The record must be the one of a
board run only up to that quantum.
"""
from __future__ import annotations

import json
import threading
from array import array

import pytest

from wire import messages as m
from wire.channel import Channel
from wire.config import RunConfig
from wire.hosts.sonar import SonarHost, run_sonar, world_ping
from wire.sched import MS
from wire.vcd import PinLog

Q = 5 * MS


def echoes(indices):
    return [[(8 + i) * MS] for i in indices]


def host(ping=echoes) -> SonarHost:
    return SonarHost(RunConfig(mission="map", room="empty", seed=1, trace=True, vcd=True),
                     ping=ping)


def record(h: SonarHost) -> tuple:
    return h.stats(), h.events.events, dict(h.events.counts), h.pins.data.tobytes()


def run_to(t_stop: int) -> tuple:
    """The reference: the board ticked in each quantum it has an event in, up to t_stop."""
    h = host()
    t = 0
    while t < t_stop:
        nxt = h.sched.next_time()
        if nxt is not None and nxt < t + Q:
            h.run(t, t + Q)
            h.done()
        t += Q
    return record(h)


def serve_beyond(t_stop: int, answer_last_ping: bool) -> tuple[SonarHost, list[str]]:
    """The board ticked past t_stop (each due quantum, the first one after t_stop too), then the
    world's STOP: at once if `answer_last_ping` is False and the board pings there."""
    world, board = Channel.pair("tick")
    frames_in, frames_out = Channel.pair("frames")
    h = host(ping=world_ping(board))           # what wire/proc.py gives the board's host
    seen = []
    loop = threading.Thread(target=run_sonar, args=(h, board, frames_out), daemon=True)
    loop.start()
    t, nxt = 0, 0
    while True:
        a = max(t, nxt // Q * Q)
        world.send(m.tick(a, a + Q))
        beyond = a >= t_stop
        while True:
            msg = world.recv()
            if msg[:1] == m.PING:
                if beyond and not answer_last_ping:
                    seen.append("stopped in a ping")
                    world.send(m.stop(t_stop, "mission"))
                    loop.join(10)
                    return h, seen
                world.send(m.ECHO + json.dumps(echoes(list(msg[1:]))).encode())
            else:
                nxt = m.NEXT.unpack_from(msg, 1)[0]
                frames_in.recv()
                break
        t = a + Q
        if beyond:
            seen.append("stopped after its DONE")
            world.send(m.stop(t_stop, "mission"))
            loop.join(10)
            return h, seen


@pytest.mark.parametrize("answer_last_ping", [True, False])
def test_a_quantum_beyond_the_worlds_last_is_dropped(answer_last_ping):
    # t_stop where the next due quantum holds a firing (a PING): 50 quanta in, the board is
    # past its set-up and fires every few tens of ms
    pings_at = []
    probe = host(ping=lambda idx: pings_at.append(probe.sched.now) or echoes(idx))
    probe.run(0, 400 * MS)
    t_ping = pings_at[2]
    t_stop = t_ping // Q * Q                  # the world's last quantum ends where the ping's begins
    h, seen = serve_beyond(t_stop, answer_last_ping)
    assert seen == ["stopped after its DONE" if answer_last_ping else "stopped in a ping"]
    assert h.sched.now > t_stop               # it did run beyond the stop...
    got = record(h)
    want = run_to(t_stop)
    assert got[0] == want[0]                  # ...and its counts are the reference's
    assert got[1] == want[1] and got[2] == want[2]
    assert got[3] == want[3]                  # pin changes, byte for byte


def test_pin_log_rollback_takes_back_what_was_spilled(tmp_path):
    class Clock:
        now = 0
    log = PinLog(Clock(), prefix="x.")
    log.SPILL_AT = 30                         # ints: a spill every 10 changes
    log.spill_to(tmp_path / "pins.data")
    for k in range(7):
        log.log("A", k & 1, t=k)
    mark = log.mark()
    for k in range(7, 40):                    # three spills after the mark
        log.log("A", k & 1, t=k)
    log.rollback(mark)
    names, widths, data = log.part()
    assert array("q", data).tolist() == [v for k in range(7) for v in (k, 0, k & 1)]
    log2 = PinLog(Clock())
    log2.log("B", 1, t=1)
    mark = log2.mark()
    log2.log("B", 0, t=2)
    log2.rollback(mark)
    assert log2.data.tolist() == [1, 0, 1]
