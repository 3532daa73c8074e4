"""wire.endpoint: every bus packet a client can send gets normal service or a documented error.

Each rule of the module docstring is shown on its own, then Hypothesis sends random packets
(whole records of any kind and time, and raw bytes of any length) to real boards: each packet is
served exactly as the run's own `serve_bus_packet` serves it, or refused with the code an
independent statement of the rules gives, with the board untouched.
"""
import socket

import pytest
from hypothesis import HealthCheck, event, given, settings, strategies as st

from emulators import platform
from wire import messages as m
from wire.config import RunConfig
from wire.endpoint import (HORIZON_NS, MAX_PACKET, MAX_STEP_NS, BusEndpoint, BusError, parse_packet,
                           recv_packet)
from wire.hosts import LightHost, LocomotionHost
from wire.hosts.board import serve_bus_packet
from wire.serve import Decoded

W, R, E = m.CYCLE_WRITE, m.CYCLE_READ, m.CYCLE_END
PLATFORM = platform.load()
CODES = {"packet-empty", "packet-oversize", "packet-length", "unknown-kind", "after-end",
         "time-negative", "time-backwards", "time-step", "time-horizon"}


def rec(kind, t, address=0x300, value=0):
    return m.CYCLE.pack(kind, value, address, t)


class Recorder:
    """A board host that logs the calls it gets."""

    def __init__(self):
        self.log = []

    def cycle_write(self, address, value, t):
        self.log.append(("w", address, value, t))

    def cycle_read(self, address, t):
        self.log.append(("r", address, t))
        return 0xA5

    def end_quantum(self, t):
        self.log.append(("e", t))


@pytest.mark.parametrize("pkt, now, code", [
    (b"", 0, "packet-empty"),
    (bytes(MAX_PACKET + 12), 0, "packet-oversize"),
    (rec(W, 1) + b"\x00", 0, "packet-length"),
    (b"\xff" * 12, 0, "unknown-kind"),                       # garbage: once an E at 2**63 - 1 ns
    (rec(W, 1) + rec(ord("X"), 2), 0, "unknown-kind"),
    (rec(E, 10) + rec(W, 11), 0, "after-end"),
    (rec(R, 10) + rec(R, 11), 0, "after-end"),
    (rec(W, -1), 0, "time-negative"),
    (rec(W, 5) + rec(W, 4), 0, "time-backwards"),
    (rec(E, 999), 1000, "time-backwards"),
    (rec(E, MAX_STEP_NS + 1001), 1000, "time-step"),
    (rec(W, 1) + rec(E, MAX_STEP_NS + 2), 0, "time-step"),
    (rec(E, HORIZON_NS + 1), HORIZON_NS - 1, "time-horizon"),
    (rec(E, 2**63 - 1), 0, "time-horizon"),
])
def test_each_broken_rule_is_its_documented_error(pkt, now, code):
    with pytest.raises(BusError) as err:
        parse_packet(pkt, now)
    assert err.value.code == code
    assert err.value.notice().startswith(f"!error {code}: ".encode())


def test_the_rules_edges_are_served():
    """Equal times, exactly 60 s in one packet, exactly the horizon, the largest whole packet."""
    assert parse_packet(rec(W, 5) + rec(W, 5) + rec(E, MAX_STEP_NS), 0) == (
        [(W, 0, 0x300, 5), (W, 0, 0x300, 5), (E, 0, 0x300, MAX_STEP_NS)], b"")
    assert parse_packet(rec(E, HORIZON_NS), HORIZON_NS - 1)[1] == b""
    most = MAX_PACKET // 12
    records, tail = parse_packet(b"".join(rec(W, i) for i in range(most)), 0)
    assert len(records) == most == 5461 and tail is None


def test_the_runs_own_status_after_the_e_is_handed_back_when_allowed():
    """The run's controller sends its status after the E (end_payload); a client may not."""
    status = b'{"behaviour":"wander"}E'
    pkt = rec(W, 1, 0x345, ord("E")) + rec(E, 2) + status
    assert parse_packet(pkt, 0, end_payload=True) == ([(W, ord("E"), 0x345, 1), (E, 0, 0x300, 2)], status)
    with pytest.raises(BusError) as err:
        parse_packet(pkt, 0)
    assert err.value.code == "packet-length"
    with pytest.raises(BusError) as err:
        parse_packet(rec(W, 1) + b"xyz", 0, end_payload=True)
    assert err.value.code == "packet-length"


def test_a_refused_packet_changes_nothing_on_the_board():
    host = Recorder()
    end = BusEndpoint(host)
    assert end.apply(rec(W, 10, 0x303, 0x80) + rec(R, 20, 0x301)) == ([b"\xa5"], None)
    with pytest.raises(BusError):
        end.apply(rec(W, 30, 0x301, 1) + rec(W, 31, 0x302, 2) + rec(E, 25))     # its third goes back
    assert host.log == [("w", 0x303, 0x80, 10), ("r", 0x301, 20)] and end.t == 20
    assert end.apply(rec(E, 40)) == ([], b"")
    assert host.log[-1] == ("e", 40)


def test_the_light_boards_writes_are_acknowledged_when_asked():
    end = BusEndpoint(Recorder(), ack_writes=True)
    assert end.apply(rec(W, 1, 0x310)) == ([b"\x00"], None)


def test_a_packet_over_64_kib_is_told_apart_from_a_cut_one():
    """The kernel cuts a SEQPACKET packet at the reader's buffer without a word; MSG_TRUNC tells."""
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        a.send(bytes(MAX_PACKET + 4))
        a.send(rec(E, 1))
        with pytest.raises(BusError) as err:
            recv_packet(b)
        assert err.value.code == "packet-oversize"
        assert recv_packet(b) == rec(E, 1)
        a.close()
        assert recv_packet(b) == b""
    finally:
        b.close()


# ------------------------------------------------------------------------------ random packets
def expected_code(pkt: bytes, now: int):
    """The rules, stated again record by record: None if the packet is to be served."""
    if not pkt:
        return "packet-empty"
    if len(pkt) > MAX_PACKET:
        return "packet-oversize"
    if len(pkt) % 12:
        return "packet-length"
    records = [m.CYCLE.unpack_from(pkt, off) for off in range(0, len(pkt), 12)]
    prev = now
    for i, (kind, _, _, t) in enumerate(records):
        if kind not in (W, R, E):
            return "unknown-kind"
        if kind in (R, E) and i < len(records) - 1:
            return "after-end"
        if t < 0:
            return "time-negative"
        if t < prev:
            return "time-backwards"
        if t > HORIZON_NS:
            return "time-horizon"
        if t > now + MAX_STEP_NS:
            return "time-step"
        prev = t
    return None


ADDRESSES = st.one_of(st.integers(0x300, 0x31F), st.integers(0, 0xFFFF))
STEPS = st.one_of(st.integers(0, 20_000), st.integers(0, 5_000_000))
EXTREMES = st.sampled_from([MAX_STEP_NS, MAX_STEP_NS + 1, HORIZON_NS, HORIZON_NS + 1, 2**62, 2**63 - 1])
MUTATIONS = ["none", "none", "none", "kind", "order", "back", "negative", "extreme", "length", "oversize"]


@st.composite
def packet(draw, t0: int):
    """A packet a master might send from t0 (writes, then W, R or E), often with one thing
    broken: a kind, a record after the R/E, a time back, below 0 or far ahead, the length; or
    raw bytes."""
    if draw(st.integers(0, 9)) == 0:
        return draw(st.binary(max_size=64))
    n = draw(st.integers(1, 6))
    kinds = [W] * (n - 1) + [draw(st.sampled_from([W, R, E]))]
    times, t = [], t0
    for _ in range(n):
        t += draw(STEPS)
        times.append(t)
    mutation, i = draw(st.sampled_from(MUTATIONS)), draw(st.integers(0, n - 1))
    if mutation == "kind":
        kinds[i] = draw(st.integers(0, 255))
    elif mutation == "order":
        kinds[i] = draw(st.sampled_from([R, E]))
    elif mutation == "back":
        times[i] = times[i - 1] - draw(st.integers(1, 10)) if i else t0 - draw(st.integers(1, 10))
    elif mutation == "negative":
        times[i] = -draw(st.integers(1, 2**63))
    elif mutation == "extreme":
        times[i] = max(t0, draw(EXTREMES))
    pkt = b"".join(m.CYCLE.pack(k, draw(st.integers(0, 255)), draw(ADDRESSES), max(-2**63, min(2**63 - 1, tt)))
                   for k, tt in zip(kinds, times))
    if mutation == "length":
        pkt = pkt[:-draw(st.integers(1, 11))] if draw(st.booleans()) else pkt + draw(st.binary(min_size=1, max_size=11))
    elif mutation == "oversize":
        pkt = pkt * (MAX_PACKET // len(pkt) + 1)
    return pkt


class Channel:
    """What serve_bus_packet sends, kept."""

    def __init__(self):
        self.sent = []

    def send(self, data):
        self.sent.append(data)


def hosts(board):
    """Two boards just powered on, behind the decode `wire.serve` puts in front of them."""
    make = {"locomotion": lambda: LocomotionHost(RunConfig(seed=1)),
            "light": lambda: LightHost(RunConfig(seed=1), ldr_source=lambda: (1.5, 3.5))}[board]
    return Decoded(make(), PLATFORM), Decoded(make(), PLATFORM)


@pytest.mark.parametrize("board", ["locomotion", "light"])
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_packets_get_service_or_a_documented_error(board, data):
    served, reference = hosts(board)
    end, ref = BusEndpoint(served, ack_writes=board == "light"), Channel()
    for _ in range(data.draw(st.integers(1, 6))):
        pkt = data.draw(packet(end.t))
        code = expected_code(pkt, end.t)
        event(code or "served")
        before = (end.t, end.packets, served.host.reads, served.host.writes)
        try:
            answers, tail = end.apply(pkt)
        except BusError as exc:
            assert exc.code == code and code in CODES
            assert (end.t, end.packets, served.host.reads, served.host.writes) == before
            continue
        assert code is None
        ref.sent.clear()
        assert tail == serve_bus_packet(reference, ref, pkt, ack_writes=board == "light")
        assert answers == ref.sent and all(len(a) == 1 for a in answers)
    assert served.host.stats() == reference.host.stats()
    assert served.events.drain() == reference.events.drain()
