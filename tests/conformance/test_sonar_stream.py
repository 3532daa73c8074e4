"""Conformance of a live sonar-board packet stream (thesis App. 3, robot.md §6; INTERFACES §6).

Aimed at --sonar-port / SONAR_PORT (a serial device or pty), else at `python -m wire.serve sonar`
at real time; skipped when only --bus / BUS is given.
The stream is read at 2400 8N1 for ~6 s of wall time: framing (`S`, nine 3-digit inch readings,
`E`, back to back), value range, packet period, and bytes no faster than 2400 baud allows.
"""
import re
import statistics
import time

import pytest
import serial

PACKET = re.compile(rb"S(\d{27})E")
BYTE_S = 10 / 2400                      # one 8N1 frame at 2400 baud
PERIOD_S = 0.43                         # 3 x 100 ms per firing group + arithmetic + 120.8 ms on the wire
MIN_IN, MAX_IN = 6, 420                 # BINH at 830 timer ticks (0.9 ms); the 6500's 35 ft


@pytest.fixture(scope="module")
def stream(sonar_port):
    """[(arrival wall time, byte)] for 6 s, starting at the first 'S'."""
    port = serial.Serial(sonar_port, baudrate=2400, bytesize=8, parity="N", stopbits=1, timeout=0.002)
    got = []
    t_end = time.monotonic() + 6.0
    try:
        while time.monotonic() < t_end:
            data = port.read(port.in_waiting or 1)
            now = time.monotonic()
            got += [(now, b) for b in data]
    finally:
        port.close()
    first = next((i for i, (_, b) in enumerate(got) if b == ord("S")), len(got))
    return got[first:]


def packets(stream):
    """(t of 'S', t of 'E', nine values) of every complete packet."""
    data = bytes(b for _, b in stream)
    return [(stream[mt.start()][0], stream[mt.end() - 1][0],
             [int(mt.group(1)[i:i + 3]) for i in range(0, 27, 3)]) for mt in PACKET.finditer(data)]


def test_the_stream_is_nothing_but_back_to_back_packets(stream):
    data = bytes(b for _, b in stream)
    whole = len(data) // 29 * 29
    assert whole >= 29 * 10, f"only {len(data)} bytes in 6 s"
    assert PACKET.sub(b"", data[:whole]) == b"", data[:whole][:120]


def test_every_reading_is_a_range_the_board_can_measure(stream):
    values = [v for _, _, vals in packets(stream) for v in vals]
    assert values and all(MIN_IN <= v <= MAX_IN for v in values), sorted(set(values))


def test_a_packet_leaves_about_every_0_43_s(stream):
    starts = [s for s, _, _ in packets(stream)]
    gaps = [b - a for a, b in zip(starts, starts[1:])]
    assert len(gaps) >= 8
    assert abs(statistics.median(gaps) - PERIOD_S) < 0.1 * PERIOD_S, gaps


def test_a_packet_takes_the_time_2400_baud_needs(stream):
    """28 frames from the start of 'S' to the end of 'E' cannot come faster than 2400 baud."""
    spans = [e - s for s, e, _ in packets(stream)]
    assert spans and statistics.median(spans) >= 0.9 * 28 * BYTE_S, spans
    assert statistics.median(spans) <= 2.0 * 29 * BYTE_S, spans
