"""A bus endpoint's reader: each packet of cycle records is checked whole before a board sees it.

The bus protocol (wire/messages.py, README "Conformance"): a packet is a run of 12-byte records
<B kind><B value><H address><q t_ns>, little-endian; `W` = posted write, `R` = read (answered
with one byte), `E` = run the board to t_ns. A client's virtual time is its own and starts at 0.

Supported: every rule below is checked for the whole packet first, so a bad packet changes
nothing on the board (no prefix of it is applied). Each broken rule is a `BusError` with a code:

  packet-empty      a packet of 0 bytes
  packet-oversize   more than MAX_PACKET (64 KiB) bytes (the run's own packets stay under 60 012)
  packet-length     a length that is not a multiple of 12
  unknown-kind      a record kind other than W, R, E
  after-end         a record after an R or an E in the same packet (each ends its packet)
  time-negative     a record time below 0
  time-backwards    a record time before the previous record's (in this packet or an earlier one)
  time-step         a packet reaching more than MAX_STEP_NS (60 s) past where the board stood:
                    no packet can make a board run for hours (a garbage E once did)
  time-horizon      a time beyond HORIZON_NS (1e6 s of virtual time, the longest UNTIL a run takes)

Ignored fields: the value of an R or an E, the address of an E. Not modelled: several reads in
one packet (the run's master never sends them; it is `after-end`). With `end_payload` (the run's
own controller, which sends its status after the E) the bytes after an E are handed back instead.
"""
from __future__ import annotations

import socket

from wire.channel import MAX_PACKET
from wire.config import UNTIL_MAX_S
from wire.messages import CYCLE, CYCLE_END as END, CYCLE_READ as READ, CYCLE_WRITE as WRITE
from wire.sched import S

MAX_STEP_NS = 60 * S
HORIZON_NS = int(UNTIL_MAX_S) * S      # the longest run the launcher accepts (UNTIL, 11.6 days)
_W, _LAST = bytes((WRITE,)), bytes((WRITE, READ, END))
NOTICE = b"!"                       # first byte of an error notice (never a 1-byte read answer)


class BusError(Exception):
    """A packet that breaks the bus protocol; `code` is one of the module docstring's codes."""

    def __init__(self, code: str, detail: str):
        super().__init__(f"{code}: {detail}")
        self.code = code

    def notice(self) -> bytes:
        """The packet a server sends before it closes the connection: b"!error <code>: ..."."""
        return NOTICE + f"error {self}".encode()


def parse_packet(pkt: bytes, now_ns: int, max_step_ns: int = MAX_STEP_NS,
                 end_payload: bool = False) -> tuple[list[tuple[int, int, int, int]], bytes | None]:
    """The packet's records (kind, value, address, t_ns), checked against a board standing at
    `now_ns`, and what follows its E: None without an E, b"" for an E that ends the packet.
    `end_payload` lets bytes follow the E (the run's controller sends its status there);
    otherwise they are `after-end`. Raises BusError for the first rule broken."""
    n = len(pkt)
    if n == 0:
        raise BusError("packet-empty", "a packet of 0 bytes")
    if n > MAX_PACKET:
        raise BusError("packet-oversize", f"{n} bytes, over the {MAX_PACKET}-byte limit")
    size = _records_size(pkt) if end_payload else n
    if size % CYCLE.size:
        raise BusError("packet-length", f"{size} bytes is not a whole number of {CYCLE.size}-byte records")
    body = pkt[:size] if size < n else pkt
    records = list(CYCLE.iter_unpack(body))
    last = len(records) - 1
    kinds, times = body[::CYCLE.size], [r[3] for r in records]
    if kinds.count(_W, 0, last) != last or kinds[last] not in _LAST:       # checked in C first
        _kind_error(records)
    if times[0] < now_ns or times[last] > min(now_ns + max_step_ns, HORIZON_NS) or times != sorted(times):
        _time_error(times, now_ns, max_step_ns)
    return records, pkt[size:] if kinds[last] == END else None


def _records_size(pkt: bytes) -> int:
    """Bytes up to and with the first E record (all of them when there is none)."""
    off = pkt.find(b"E")
    while off >= 0:
        if off % CYCLE.size == 0 and off + CYCLE.size <= len(pkt):
            return off + CYCLE.size
        off = pkt.find(b"E", off + 1)
    return len(pkt)


def _kind_error(records) -> None:
    last = len(records) - 1
    for i, (kind, _, _, _) in enumerate(records):
        if kind not in (WRITE, READ, END):
            raise BusError("unknown-kind", f"record {i}: kind 0x{kind:02X} is none of W, R, E")
        if kind != WRITE and i != last:
            raise BusError("after-end", f"record {i}: {chr(kind)} is followed by {last - i} more "
                                        f"record(s) in its packet")


def _time_error(times: list[int], now_ns: int, max_step_ns: int) -> None:
    prev = now_ns
    for i, t in enumerate(times):
        if t < 0:
            raise BusError("time-negative", f"record {i}: t = {t} ns")
        if t < prev:
            raise BusError("time-backwards", f"record {i}: t = {t} ns is before {prev} ns")
        if t > HORIZON_NS:
            raise BusError("time-horizon", f"record {i}: t = {t} ns is beyond the {HORIZON_NS // S} s horizon")
        if t > now_ns + max_step_ns:
            raise BusError("time-step", f"record {i}: t = {t} ns is more than {max_step_ns // S} s past "
                                        f"the board's {now_ns} ns")
        prev = t


def recv_packet(sock: socket.socket) -> bytes:
    """One packet from a SEQPACKET socket, b"" when the peer hung up; BusError for one over
    MAX_PACKET (the kernel would cut it silently at the buffer size; MSG_TRUNC tells)."""
    data, _, flags, _ = sock.recvmsg(MAX_PACKET)
    if flags & socket.MSG_TRUNC:
        raise BusError("packet-oversize", f"over the {MAX_PACKET}-byte limit")
    return data


class BusEndpoint:
    """One client's bus cycles applied to a board host (cycle_write / cycle_read / end_quantum),
    each packet checked whole first. Time starts at 0 for each client. A board that is sent no
    E (the light board in a run) needs max_step_ns=HORIZON_NS: its cycles may be minutes apart."""

    def __init__(self, host, ack_writes: bool = False, max_step_ns: int = MAX_STEP_NS,
                 end_payload: bool = False):
        self.host = host
        self.ack_writes = ack_writes     # the light board's master waits for each write
        self.max_step_ns = max_step_ns
        self.end_payload = end_payload
        self.t = 0                       # the last record time served
        self.packets = self.cycles = 0

    def apply(self, pkt: bytes) -> tuple[list[bytes], bytes | None]:
        """The answer packets (in order) and, for a packet that ended the quantum (an E), the
        bytes after it (b"" unless `end_payload`); None when it had no E."""
        records, tail = parse_packet(pkt, self.t, self.max_step_ns, self.end_payload)
        host, answers = self.host, []
        for kind, value, address, t in records:
            if kind == WRITE:
                host.cycle_write(address, value, t)
                if self.ack_writes:
                    answers.append(b"\x00")
            elif kind == READ:
                answers.append(bytes((host.cycle_read(address, t),)))
            else:
                host.end_quantum(t)
        self.t = records[-1][3]
        self.packets += 1
        self.cycles += len(records)
        return answers, tail
