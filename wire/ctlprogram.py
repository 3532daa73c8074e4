"""The controller process protocol, host side: the thesis program's place taken by a program
outside Python (CONTROLLER=c: the C runtime; CONTROLLER=external: any program that connects).

The program keeps the CPU's virtual time and the kernel; everything else stays in the controller
host: COM2's 16550 and its sonar-line frames, the ISA bus master, the traces, faults and the
monitor. Per quantum the host sends Q(t1); the program answers with its cycles as they happen
and ends with E. Transport: AF_UNIX SOCK_SEQPACKET, each packet a run of the bus protocol's
12-byte records `<B kind><B value><H address><q t_ns>` (little-endian, wire/messages.py's layout):

  program -> host   H  hello, address = protocol version (1); the first packet
                    W  posted write of `value` to port `address` at `t_ns` (batched)
                    R  read of port `address` at `t_ns`: the last record of its packet
                    E  the quantum is done, `t_ns` = the program's clock (>= t1)
                    J  one record, then a UTF-8 JSON object: an event or host hook (below)
  host -> program   P  one record, then the parameters as UTF-8 "key=value" lines (after H)
                    Q  run until the clock reaches `t_ns`
                    A  the answer to a read: `value`, `address` = the port, `t_ns` = the read's
                    S  stop: the run is over (the program exits)

J objects: {"op": "console", "text"}, {"op": "event", "event": {"kind", ...}},
{"op": "behaviour", "name"}, {"op": "result", "outcome", "reason"}, {"op": "packet", "d": [9]},
{"op": "report", "key", "value"}, {"op": "task-returned", "task", "prio"}, {"op": "exit"} (the
program ends, as by returning to DOS: reported, and the CPU is silent for the rest of the run).
Console lines, events and task-returned reports are kept up to MAX_EVENT_BYTES (16 MiB of packets);
after that they are counted (`events_dropped`) and one `program-events-dropped` event says so.

A program that breaks the protocol (garbage, a packet over MAX_PACKET bytes, a cycle outside its
quantum or back in time, a read not last in its packet, a quantum it never ends (more than four
times the bus cycles it can hold at io_cycle_ns each, or MAX_NOTES_PER_QUANTUM J packets),
hanging up, silence longer than `silence_s` wall seconds, or never connecting within
CONTROLLER_WAIT) is reported as a protocol event on wire "controller-program" and ends the
mission as a failure with that reason at the end of the quantum; the rest of the run stops
cleanly, nothing hangs. The wall clock is read only to end such a broken case.
"""
from __future__ import annotations

import json
import os
import resource
import select
import signal
import socket
import struct
import subprocess
import tempfile
import time
import weakref
from pathlib import Path

REC = struct.Struct("<BBHq")
VERSION = 1
MAX_PACKET = 65536
MAX_EVENT_BYTES = 16 << 20      # J console lines and events a program reports, kept; the rest counted
MAX_NOTES_PER_QUANTUM = 100_000  # J packets in one quantum: more is a program that never ends it
_REPORTED = ("console", "event", "task-returned")
WIRE = "controller-program"
H, W, R, E, J = (ord(c) for c in "HWREJ")
P, Q, A, S = (ord(c) for c in "PQAS")
PROTECTED_STATS = {"reads", "writes", "writes_by_address", "line_bytes", "packets_accepted",
                   "packets_rejected", "uart_protocol_events", "faults", "mission_result", "program"}


class ProgramError(Exception):
    """The program broke the protocol (the message says how)."""


def param_lines(params: dict) -> bytes:
    """The P packet's text: one `key=value` per line (tuples as comma lists, None as empty)."""
    lines = []
    for key, value in params.items():
        if value is None:
            value = ""
        elif isinstance(value, (tuple, list)):
            value = ",".join(str(v) for v in value)
        text = str(value).replace("\n", " ")
        lines.append(f"{key}={text}")
    return ("\n".join(lines) + "\n").encode()


class ProgramLink:
    """The CPU context of ControllerHost when the program is outside Python (`run_until`)."""

    def __init__(self, host, cfg, params: dict, io_cycle_ns: int, tick_hz: int = 200):
        self.host, self.cfg = host, cfg
        self.mode = cfg.controller
        self.params = {**params, "rt.io_cycle_ns": io_cycle_ns, "rt.tick_hz": tick_hz}
        self.silence_s = max(1.0, cfg.watchdog_s / 2)
        self.now_ns = 0
        self.sock: socket.socket | None = None
        self.proc: subprocess.Popen | None = None
        self.listener: socket.socket | None = None
        self.failed: str | None = None
        self.exited = False                      # {"op": "exit"}: the program ended by itself
        self.round_trips = self.packets_in = self.quanta = 0
        self.reports: dict = {}
        self.event_bytes = self.events_dropped = 0
        self.program_cpu_s = None                # CONTROLLER=c: the program's own CPU, at close
        self._tmp = None
        self.socket_path = None
        self._start_failure = None
        self._socks: list = []                   # for the finalizer: closed first, so the program ends
        host.bb.clock = lambda: self.now_ns      # the Blackboard's events at the program's time
        try:
            if self.mode == "c":
                self._spawn()
            else:
                self._listen()
        except (ProgramError, OSError) as exc:     # reported at the first quantum, as a failure
            self._start_failure = str(exc)
        self._finalizer = weakref.finalize(self, _cleanup, self.proc, self.listener, self.socket_path,
                                           self._socks)

    # ------------------------------------------------------------------ connection
    def _spawn(self) -> None:
        if not self.cfg.program_exe:               # in-process callers may give only PROGRAM
            from wire import cprogram
            from wire.config import DEFAULT_C_PROGRAM, ConfigError
            try:
                self.cfg.program_exe = cprogram.build(self.cfg.program or DEFAULT_C_PROGRAM)
            except ConfigError as exc:
                raise ProgramError(str(exc)) from None
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        out = self.params.get("out_dir")
        cwd = out if out else self._tempdir()
        env = {**os.environ, "ROBOT_FD": str(theirs.fileno())}
        self.proc = subprocess.Popen([self.cfg.program_exe], pass_fds=[theirs.fileno()], env=env,
                                     cwd=cwd, stdin=subprocess.DEVNULL, stdout=2)
        theirs.close()
        self.sock = ours
        self._socks.append(ours)

    def _tempdir(self) -> str:
        """A directory of our own when the run keeps none (TRACE=0, tests): removed at close."""
        self._tmp = tempfile.TemporaryDirectory(prefix="robot-c-")
        return self._tmp.name

    def _listen(self) -> None:
        # OUT even when the run keeps no traces (TRACE=0): the launcher printed OUT/controller.sock
        out = self.cfg.out_dir or self.params.get("out_dir") or self._tempdir()
        path = str(Path(out) / "controller.sock")
        if len(path.encode()) > 107:
            raise ProgramError(f"socket path too long for AF_UNIX: {path}")
        if os.path.lexists(path):
            os.unlink(path)
        self.listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self.listener.bind(path)
        os.chmod(path, 0o600)
        self.listener.listen(1)
        self.socket_path = path

    def _accept(self) -> None:
        deadline = time.monotonic() + self.cfg.controller_wait_s
        progress = getattr(self.host, "progress", None)
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise ProgramError(f"no program connected to {self.socket_path} within "
                                   f"CONTROLLER_WAIT={self.cfg.controller_wait_s:g} s")
            if select.select([self.listener], [], [], min(1.0, left))[0]:
                self.sock, _ = self.listener.accept()
                self._socks.append(self.sock)
                self.listener.close()              # one program: a second one is refused at once
                os.unlink(self.socket_path)
                return
            if progress is not None:
                progress.waiting("program connect")    # a wait the watchdog must not end

    def _hello(self) -> None:
        if self.sock is None:
            self._accept()
        pkt = self._recv("its hello")
        if len(pkt) != REC.size or pkt[0] != H:
            raise ProgramError(f"not a controller program: its first packet is {pkt[:16].hex(' ')} "
                               f"(expected one H record)")
        version = REC.unpack(pkt)[2]
        if version != VERSION:
            raise ProgramError(f"protocol version {version}; this emulator speaks {VERSION}")
        self._send(REC.pack(P, 0, 0, 0) + param_lines(self.params))

    def _send(self, data: bytes) -> None:
        try:
            self.sock.send(data)
        except OSError as exc:
            raise ProgramError(f"hung up ({exc.strerror or exc})") from None

    def _recv(self, waiting_for: str) -> bytes:
        if not select.select([self.sock], [], [], self.silence_s)[0]:
            raise ProgramError(f"silent for {self.silence_s:g} s of wall time (waiting for "
                               f"{waiting_for})")
        try:
            pkt, _, flags, _ = self.sock.recvmsg(MAX_PACKET)
        except OSError as exc:
            raise ProgramError(f"hung up ({exc.strerror or exc})") from None
        if flags & socket.MSG_TRUNC:            # the kernel cut it: never read as records
            raise ProgramError(f"a packet over the {MAX_PACKET}-byte limit (waiting for {waiting_for})")
        if not pkt:
            raise ProgramError(f"hung up{self._how_it_ended()} (waiting for {waiting_for})")
        self.packets_in += 1
        return pkt

    def _how_it_ended(self) -> str:
        """', exit status N' or ', killed by SIGSEGV' for a spawned program that has ended."""
        if self.proc is None:
            return ""
        try:
            code = self.proc.wait(timeout=1)
        except subprocess.TimeoutExpired:
            return ""
        if code < 0:
            try:
                return f", killed by {signal.Signals(-code).name}"
            except ValueError:
                return f", killed by signal {-code}"
        return f", exit status {code}"

    # ------------------------------------------------------------------ a quantum
    def run_until(self, t1: int) -> None:
        if self._start_failure is not None:
            self._fail(self._start_failure)
            self._start_failure = None
        if self.failed is None and not self.exited:
            try:
                if self.quanta == 0:
                    self._hello()
                self._quantum(t1)
            except ProgramError as exc:
                self._fail(str(exc))
        if self.failed is not None or self.exited:
            self.now_ns = max(self.now_ns, t1)     # the CPU is silent from here on
        self.quanta += 1

    def _quantum(self, t1: int) -> None:
        self._send(REC.pack(Q, 0, 0, t1))
        host = self.host
        # an I/O takes io_cycle_ns: four times the cycles the quantum holds is a program that
        # never ends it (a flood at one time stamp), refused at once rather than by the watchdog
        limit = 4 * max(0, t1 - self.now_ns) // max(1, self.params["rt.io_cycle_ns"]) + 4096
        cycles = notes = 0
        while True:
            pkt = self._recv(f"the end of the quantum ending at {t1} ns")
            if pkt[0] == J:
                notes += 1
                if notes > MAX_NOTES_PER_QUANTUM:
                    raise ProgramError(f"more than {MAX_NOTES_PER_QUANTUM} J packets in the quantum "
                                       f"ending at {t1} ns (it never ends)")
                self._json(pkt)
                if self.exited:
                    self.close()
                    return
                continue
            if len(pkt) % REC.size:
                raise ProgramError(f"a {len(pkt)}-byte packet (records are 12 bytes): "
                                   f"{pkt[:16].hex(' ')}")
            writes = []
            records = list(REC.iter_unpack(pkt))
            last = len(records) - 1
            cycles += len(records)
            if cycles > limit:
                raise ProgramError(f"more than {limit} bus cycles in the quantum ending at {t1} ns "
                                   f"(an I/O takes {self.params['rt.io_cycle_ns']} ns: it never ends)")
            for i, (kind, value, address, t) in enumerate(records):
                if kind == W:
                    self._check_time(t, t1, "write")
                    writes.append((address, value, t))
                    continue
                if writes:
                    self._flush(writes)
                    writes = []
                if kind == R:
                    if i != last:
                        raise ProgramError("a read record not last in its packet")
                    self._check_time(t, t1, "read")
                    self.round_trips += 1
                    self._send(REC.pack(A, host.inportb(address, t) & 0xFF, address, t))
                elif kind == E:
                    if i != last:
                        raise ProgramError("an end record not last in its packet")
                    if t < t1:
                        raise ProgramError(f"ended the quantum at {t} ns, before its end {t1} ns")
                    self.now_ns = t
                    return
                else:
                    raise ProgramError(f"garbage: record kind 0x{kind:02X} "
                                       f"({REC.pack(kind, value, address, t).hex(' ')})")
            if writes:
                self._flush(writes)

    def _check_time(self, t: int, t1: int, what: str) -> None:
        if t < self.now_ns or t >= t1:
            raise ProgramError(f"a {what} at {t} ns, outside its quantum's time "
                               f"[{self.now_ns}, {t1}) ns")
        self.now_ns = t

    def _flush(self, writes: list) -> None:
        """Posted writes, in order at their times: runs to the bus in one call, COM2 one by one."""
        self.host.outportb_burst(writes)

    # ------------------------------------------------------------------ events and hooks
    def _json(self, pkt: bytes) -> None:
        t = REC.unpack_from(pkt)[3]
        if t < self.now_ns:
            raise ProgramError(f"an event at {t} ns, before its last cycle at {self.now_ns} ns")
        self.now_ns = t
        try:
            msg = json.loads(pkt[REC.size:].decode(errors="replace"))   # UTF-8; other bytes as U+FFFD
            op = msg["op"]
        except (ValueError, KeyError, TypeError, UnicodeDecodeError):
            raise ProgramError(f"garbage after a J record: {pkt[REC.size:REC.size + 40]!r}") from None
        handler = _HOOKS.get(op)
        if handler is None:
            raise ProgramError(f"unknown J op {str(op)[:40]!r}")
        if op in _REPORTED and not self._keep(len(pkt), t):
            return
        try:
            handler(self, round(t / 1e9, 9), msg)
        except (KeyError, TypeError, ValueError) as exc:
            raise ProgramError(f"a {op} message without what it needs ({exc})") from None

    def _keep(self, size: int, t: int) -> bool:
        """Whether a reported line or event is kept: the first MAX_EVENT_BYTES of them are, the
        rest counted (a program printing without end must not fill the controller's memory)."""
        if self.event_bytes + size <= MAX_EVENT_BYTES:
            self.event_bytes += size
            return True
        self.events_dropped += 1
        if self.events_dropped == 1:
            self.host.events({"kind": "protocol", "wire": WIRE, "what": "program-events-dropped",
                              "kept_bytes": self.event_bytes, "t": round(t / 1e9, 9)})
        return False

    def _fail(self, reason: str) -> None:
        self.failed = reason
        host = self.host
        host.events.protocol(WIRE, "program-failed", reason=reason, controller=self.mode)
        if host.bb.mission_result is None:
            host.bb.mission_result = ("failure", f"controller program: {reason}")
        self.close()

    # ------------------------------------------------------------------ end
    def close(self) -> None:
        if self.sock is not None:
            try:
                self.sock.send(REC.pack(S, 0, 0, self.now_ns))
            except OSError:
                pass
            self.sock.close()
            self.sock = None
        self._finalizer()
        if self.proc is not None and self.program_cpu_s is None:
            ru = resource.getrusage(resource.RUSAGE_CHILDREN)     # the program: this host's child
            self.program_cpu_s = round(ru.ru_utime + ru.ru_stime, 3)
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def stats(self) -> dict:
        return {"controller": self.mode, "executable": self.cfg.program_exe, "quanta": self.quanta,
                "read_round_trips": self.round_trips, "packets_in": self.packets_in,
                "program_cpu_s": self.program_cpu_s,
                "failed": self.failed, "exited": self.exited, "events_dropped": self.events_dropped}


def _cleanup(proc, listener, socket_path, socks) -> None:
    """The spawned program ends (S sent, or its socket closed; SIGTERM after 2 s), the listening
    socket goes."""
    for sock in socks:
        sock.close()
    if proc is not None and proc.poll() is None:
        try:
            proc.wait(timeout=2)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(timeout=2)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    if listener is not None:
        listener.close()
    if socket_path and os.path.lexists(socket_path):
        os.unlink(socket_path)


# ---------------------------------------------------------------------- the J ops
def _console(link, t, msg):
    link.host.events({"t": t, "kind": "console", "text": str(msg["text"])})


def _event(link, t, msg):
    ev = dict(msg["event"])
    if not isinstance(ev.get("kind"), str):
        raise ValueError("an event needs a string kind")
    link.host.events({"t": t, **ev})


def _behaviour(link, t, msg):
    name = msg["name"]
    link.host.bb.active_behaviour = None if name is None else str(name)


def _result(link, t, msg):
    outcome = msg["outcome"]
    if outcome not in ("success", "failure"):
        raise ValueError(f"outcome {str(outcome)[:20]!r} (success or failure)")
    if link.host.bb.mission_result is None:
        link.host.bb.mission_result = (outcome, str(msg.get("reason", "")))


def _packet(link, t, msg):
    d = [int(v) for v in msg["d"]]
    if len(d) != 9:
        raise ValueError("a packet has nine distances")
    link.host.bb.on_packet(t, d)


def _report(link, t, msg):
    key = str(msg["key"])
    if key in PROTECTED_STATS:
        raise ValueError(f"{key} is the host's own figure")
    link.reports[key] = msg["value"]


def _task_returned(link, t, msg):
    link.host.events({"kind": "protocol", "wire": "kernel", "what": "task-returned",
                      "task": str(msg["task"]), "prio": int(msg["prio"]), "t": t})


def _exit(link, t, msg):
    link.exited = True
    link.host.events({"kind": "protocol", "wire": WIRE, "what": "program-exited", "t": t})


_HOOKS = {"exit": _exit, "console": _console, "event": _event, "behaviour": _behaviour,
          "result": _result, "packet": _packet, "report": _report, "task-returned": _task_returned}

