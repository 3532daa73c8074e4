"""Live, passive python-can access to a running robot's ISA bus.

The controller serves `<run dir>/bus.sock` (AF_UNIX SEQPACKET) while it runs; every client gets
each bus cycle as a 12-byte record (`wire.messages.CYCLE`). `RobotBusMonitor` is a python-can
interface plugin (entry point `robotbus`), so python-can's own tools attach to a live run:

    python -m can.logger -i robotbus -c runs/<run>/bus.sock
    python -m can.viewer -i robotbus -c runs/<run>/bus.sock

Messages map as `wire.buslog` documents (id = I/O address, is_rx = read). The monitor is passive:
`send()` refuses. No client can harm the run:
  * at most MAX_CLIENTS (16) monitors at once; one more is sent the notice b"!busy: ..." and closed
    at once (so a thousand connections cost the controller no descriptors);
  * a client that cannot keep up loses cycles (counted, per client and in `stats()`) instead of
    slowing the run; one that takes nothing for STUCK_PUBLISHES flushes in a row is disconnected;
  * at the end of the run each client gets b"!end: ..." (with the cycles it lost) and EOF;
    `publish` after `close` does nothing.
Packets starting with b"!" are such notices (UTF-8 text); every other packet is whole records.

The client ends the python-can way and the command-line way at once: the end of the run is
`RunEnded`, a `can.CanOperationError` that is also a `SystemExit` with code 0, because python-can's
tools (can.logger, can.viewer) catch only KeyboardInterrupt around `recv`: so `can.logger` stops,
closes its file and exits 0 with no traceback, while a program sees a `can.CanError`. A refusal
is the same with exit code 1 and one line (`robotbus: busy: ...`). No run at the path is a plain
`can.CanInitializationError` (python-can's CLI wraps any error of a bus's start in its own
"Unable to instantiate bus" traceback; a program must get the error, not an exit).
"""
from __future__ import annotations

import collections
import select
import socket

import can

from wire import messages as m
from wire.buslog import cycle_message
from wire.busmonitor import NOTICE

class RunEnded(can.CanOperationError, SystemExit):
    """The run ended: a can error for programs, a quiet exit 0 for python-can's tools."""

    def __init__(self, message: str):
        super().__init__(message)
        self.code = 0


class MonitorRefused(can.CanOperationError, SystemExit):
    """The run refused this monitor (or sent what no run sends): exit 1 with one line."""

    def __init__(self, message: str):
        super().__init__(message)
        self.code = f"robotbus: {message}"


class RobotBusMonitor(can.BusABC):
    """python-can bus that receives a live run's ISA cycles (passive)."""

    def __init__(self, channel: str, **kwargs):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            self.sock.connect(channel)
        except (OSError, ValueError) as exc:
            self.sock.close()
            raise can.CanInitializationError(f"robotbus: no run serves {channel!r} "
                                             f"({getattr(exc, 'strerror', None) or exc})") from None
        self._queue: collections.deque[can.Message] = collections.deque()
        self.channel_info = f"robot ISA bus monitor at {channel}"
        super().__init__(channel=channel, **kwargs)

    def _recv_internal(self, timeout):
        if not self._queue:
            ready, _, _ = select.select([self.sock], [], [], timeout)
            if not ready:
                return None, False
            self._take(self._recv())
        return self._queue.popleft(), False

    def _recv(self) -> bytes:
        try:
            data = self.sock.recv(1 << 16)
        except OSError as exc:
            raise RunEnded(f"the run's bus monitor went away ({exc.strerror})") from None
        if not data:
            raise RunEnded("the run ended (its controller closed the bus monitor)")
        return data

    def _take(self, data: bytes) -> None:
        if data[:1] == NOTICE:
            text = data[1:].decode("utf-8", "replace")
            if text.startswith("end:"):
                raise RunEnded(text[4:].strip())
            raise MonitorRefused(text)
        if len(data) % m.CYCLE.size:
            raise MonitorRefused(f"a packet of {len(data)} bytes is not whole cycle records")
        for kind, value, address, t in m.CYCLE.iter_unpack(data):
            self._queue.append(cycle_message(t, address, value, kind == m.CYCLE_READ))

    def send(self, msg, timeout=None):
        raise can.CanOperationError("the robot bus monitor is passive")

    def shutdown(self):
        if not self._is_shutdown:
            self.sock.close()
        super().shutdown()
