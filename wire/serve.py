"""One board on its own, for the conformance kit and for outside tools (INTERFACES §6).

  python -m wire.serve sonar [--room R] [--seed N] [--speed K] [--until S] [--faults F]
      The sonar board (App. 3 firmware, three Polaroid modules) with the robot parked at the
      room's start pose, its packets on a new pty paced at K x real time (default 1, so a serial
      client sees the real 2400-baud timing). Prints `pty <path>` on stdout when ready.
  python -m wire.serve locomotion --bus PATH [--faults F] [--once]
      The locomotion board (two 8255s, two HCTL-1100s, wheels standing still) on the SEQPACKET
      socket PATH. Prints `bus <path>` when listening.
  python -m wire.serve light --bus PATH [--ldr LEFT_V,RIGHT_V] [--faults F] [--once]
      The light board (ADC0808 at 0x310), its two LDR dividers held at the given volts.
  Every board: [--events FILE] [--max-events N].

The bus endpoint protocol is the run's own bus channel (wire/messages.py): each packet is a run
of 12-byte records <B kind><B value><H address><q t_ns> (little-endian); kind 'W' = write
(posted: no answer), 'R' = read (the last record of its packet; answered with one byte), 'E' =
run the board to t_ns. Virtual time is the client's: each record carries it and must not go back.

Clients: one at a time, each given a board just powered on (its time starts at 0); a client
that connects while another is served gets the packet b"!busy: ..." and is closed at once
(within REFUSALS_SHOWN = 10                 # lines for refused clients; the rest are counted
REFUSE_AFTER_S = 0.5 s while the first is sending: its hang-up may be queued behind).
After a client hangs up the server waits for the next (with --once it exits instead).
Errors: a packet that breaks a rule of `wire.endpoint` (empty, over 64 KiB, not whole records,
unknown kind, records after R/E, time negative, going back, more than 60 s ahead in one packet,
beyond 1e6 s) is not applied; the client gets b"!error <code>: <detail>" and is closed, and the
server writes one line `serve: client N: error <code>: ...` on stderr and goes on. So does a
client that leaves its answers unread until its socket is full (`answers-unread`).
Protocol events (each board's, e.g. `address-not-decoded`) go as JSON lines to stderr or to
--events FILE: the first --max-events (default 1000) of the server's life, then only counted;
each client's end is one line with its packet, cycle and event counts.
Sonar line: the pty is a live line: while nobody reads it (or a reader is slower than the
board), the oldest bytes are dropped and counted, never blocking the board. A pty cannot tell
its readers apart: two readers split the bytes between them (open one only).
Either server ends on SIGTERM/SIGINT (or at --until for the sonar), removing its socket; exit 0.
Bad options are one line `serve: ...` and exit 2, before anything starts.
"""
from __future__ import annotations

import argparse
import json
import os
import select
import signal
import socket
import stat
import sys
import time
import tty

from wire.channel import Listener
from wire.config import (SEED_MAX, UNTIL_MAX_S, UNTIL_MIN_S, ConfigError, RunConfig, finite_number,
                         integer, parse_floats, speed_factor)
from wire.endpoint import BusEndpoint, BusError, recv_packet
from wire.hosts import LightHost, LocomotionHost, SonarHost, WorldHost
from wire.sched import MS, S

QUANTUM_NS = 5 * MS
MAX_EVENTS = 1000
REFUSALS_SHOWN = 10                 # lines for refused clients; the rest are counted
REFUSE_AFTER_S = 0.5                # a second client waits at most this while the first sends on
SUN_PATH_MAX = 107                  # bytes of an AF_UNIX path (sockaddr_un.sun_path, less the NUL)


class _Stop(Exception):
    pass


def _raise_stop(*_):
    raise _Stop


class EventLog:
    """A board's events as JSON lines: the first `limit` written, the rest counted (bounded)."""

    def __init__(self, fh, limit: int):
        self.fh, self.limit = fh, limit
        self.total = 0
        self.hidden: dict[str, int] = {}

    def write(self, events: list[dict]) -> None:
        if not events:
            return
        for ev in events:
            self.total += 1
            if self.total <= self.limit:
                self.fh.write(json.dumps(ev, sort_keys=True) + "\n")
            else:
                key = ev.get("what", ev.get("kind", "?"))
                self.hidden[key] = self.hidden.get(key, 0) + 1
        self.fh.flush()

    def summary(self) -> str:
        if not self.hidden:
            return f"{self.total} events"
        return (f"{self.total} events, {self.total - self.limit} past --max-events={self.limit} "
                f"only counted: {json.dumps(self.hidden, sort_keys=True)}")


def say(text: str) -> None:
    print(f"serve: {text}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------- sonar
class LiveLine:
    """The server's end of a pty that never blocks: while nobody reads, the oldest bytes go."""

    def __init__(self):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        os.set_blocking(self.slave, False)
        self.path = os.ttyname(self.slave)
        self.dropped = 0

    def write(self, data: bytes) -> None:
        while data:
            try:
                data = data[os.write(self.master, data):]
            except BlockingIOError:
                gone = self._discard()
                if not gone:                  # nothing queued to drop: these bytes go instead
                    self.dropped += len(data)
                    return
                self.dropped += gone

    def _discard(self) -> int:
        """Read away the oldest bytes no reader took (the line's own end; a reader has its own)."""
        try:
            return len(os.read(self.slave, 8192))
        except BlockingIOError:
            return 0

    def close(self) -> None:
        os.close(self.master)
        os.close(self.slave)


def serve_sonar(cfg: RunConfig, room, speed: float, until_s: float | None, log: EventLog) -> None:
    """Firmware + world in lockstep; each quantum's bytes reach the pty at their wall time."""
    world = WorldHost(cfg, room)
    line = LiveLine()
    sonar = SonarHost(cfg, ping=world.ping, line_out=line.write)
    print(f"pty {line.path}", flush=True)
    wall0, t = time.monotonic(), 0
    try:
        while until_s is None or t < until_s * S:
            t1 = t + QUANTUM_NS
            world.step(t, t1)
            sonar.run(t, t1)
            if speed > 0:
                time.sleep(max(0.0, wall0 + t1 / S / speed - time.monotonic()))
            sonar.done()
            log.write(sonar.events.drain())
            log.write(world.events.drain())
            t = t1
    finally:
        line.close()
        say(f"sonar: {t / S:g} virtual s, {line.dropped} bytes dropped unread, {log.summary()}")


# --------------------------------------------------------------------------------------- bus
class BusServer:
    """A bus endpoint on a path: one client at a time, each with a fresh board."""

    def __init__(self, make_host, path: str, log: EventLog):
        self.make_host, self.path, self.log = make_host, path, log
        self.listener = Listener(path)
        self.clients = self.refused = 0

    def serve(self, once: bool) -> None:
        print(f"bus {self.path}", flush=True)
        while True:
            conn, _ = self.listener.sock.accept()
            self.clients += 1
            self.serve_client(conn, self.clients)
            if once:
                return

    def serve_client(self, conn: socket.socket, n: int) -> None:
        host = self.make_host()
        end = BusEndpoint(host)
        why, waiting = "hung up", None
        try:
            while True:
                ready, _, _ = select.select([conn, self.listener.sock], [], [])
                if conn in ready:                    # first: its hang-up may already be queued
                    pkt = recv_packet(conn)
                    if not pkt:
                        break
                    answers, _ = end.apply(pkt)
                    self.log.write(host.events.drain())
                    for a in answers:
                        conn.send(a, socket.MSG_DONTWAIT)
                if self.listener.sock in ready:
                    waiting = waiting or time.monotonic()
                    if conn not in ready or time.monotonic() - waiting > REFUSE_AFTER_S:
                        self.refuse(n)
                        waiting = None
        except BusError as exc:
            why = f"error {exc}"
            _send_quietly(conn, exc.notice())
        except BlockingIOError:
            why = "error answers-unread: its socket is full of answers it has not read"
            _send_quietly(conn, b"!" + why.encode())
        except (ConnectionResetError, BrokenPipeError):
            pass
        except _Stop:
            why = "cut off: the server was stopped"
            raise
        finally:
            conn.close()
            self.log.write(host.events.drain())
            refused = f", {self.refused} clients refused so far" if self.refused else ""
            say(f"client {n}: {why} after {end.packets} packets, {end.cycles} cycles, t = {end.t} ns; "
                f"{self.log.summary()}{refused}")

    def refuse(self, serving: int) -> None:
        conn, _ = self.listener.sock.accept()
        _send_quietly(conn, b"!busy: this endpoint serves one client at a time")
        conn.close()
        self.refused += 1
        if self.refused <= REFUSALS_SHOWN:
            more = "; further refusals only counted" if self.refused == REFUSALS_SHOWN else ""
            say(f"refused a second client while serving client {serving}{more}")

    def close(self) -> None:
        self.listener.close()


def _send_quietly(conn: socket.socket, data: bytes) -> None:
    try:
        conn.send(data, socket.MSG_DONTWAIT)
    except OSError:
        pass


def bus_path(path: str) -> str:
    """--bus: a path a socket can be bound to, where no other file or live server is."""
    if len(os.fsencode(path)) > SUN_PATH_MAX:
        raise ConfigError(f"--bus={path!r}: {len(os.fsencode(path))} bytes, over the {SUN_PATH_MAX}-byte "
                          f"limit of a Unix socket path")
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise ConfigError(f"--bus={path!r}: {exc.strerror}") from None
    if st is not None and not stat.S_ISSOCK(st.st_mode):
        raise ConfigError(f"--bus={path!r}: exists and is not a socket (not replaced)")
    if st is not None and _listening(path):
        raise ConfigError(f"--bus={path!r}: another server is listening there")
    if not os.path.isdir(os.path.dirname(os.path.abspath(path))):
        raise ConfigError(f"--bus={path!r}: no such directory")
    return path


def _listening(path: str) -> bool:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        s.connect(path)
        return True
    except OSError:
        return False
    finally:
        s.close()


class Decoded:
    """The platform's 74HCT138 decode in front of a board on its own: a cycle to an address the
    board does not claim never reaches it (a read floats to 0xFF, as on the robot's bus), and is
    a protocol event `address-not-decoded` on wire "isa-bus"."""

    def __init__(self, host, platform: dict):
        self.host, self.events = host, host.events
        isa = platform["isa"]
        self.floating = isa["floating_value"]
        self.claims = {a for seg in isa["segments"] if seg["board"] == host.name
                       for a in range(seg["base"], seg["base"] + seg["size"])}

    def cycle_write(self, address: int, value: int, t: int) -> None:
        if address in self.claims:
            self.host.cycle_write(address, value, t)
        else:
            self._not_decoded(address, t, value=value)

    def cycle_read(self, address: int, t: int) -> int:
        if address in self.claims:
            return self.host.cycle_read(address, t)
        self._not_decoded(address, t)
        return self.floating

    def end_quantum(self, t1: int) -> None:
        self.host.end_quantum(t1)

    def _not_decoded(self, address: int, t: int, **detail) -> None:
        self.host.sched.run_until(t)          # the event's time is the cycle's
        self.events.protocol("isa-bus", "address-not-decoded", address=f"0x{address:03X}", **detail)


def _bus_host(cfg: RunConfig, args):
    """A factory of freshly powered-on boards (one per client), behind the platform's decode."""
    from emulators import platform as platform_mod
    plat = platform_mod.load()
    if args.board == "locomotion":
        return lambda: Decoded(LocomotionHost(cfg), plat)
    volts = parse_floats("--ldr", args.ldr, 2, "left,right (volts, 0-5)",
                         [("left", 0.0, 5.0), ("right", 0.0, 5.0)])
    return lambda: Decoded(LightHost(cfg, ldr_source=lambda: volts), plat)


# --------------------------------------------------------------------------------------- options
class _Parser(argparse.ArgumentParser):
    def error(self, message):               # one line, exit 2 (argparse prints the usage too)
        say(message)
        sys.exit(2)


ONLY = {"--bus": ("locomotion", "light"), "--once": ("locomotion", "light"), "--ldr": ("light",),
        "--speed": ("sonar",), "--until": ("sonar",), "--room": ("sonar",), "--sonar": ("sonar",),
        "--image": ("sonar",)}


def parse(argv) -> argparse.Namespace:
    ap = _Parser(prog="python -m wire.serve", description=__doc__.split("\n\n")[0])
    ap.add_argument("board", choices=["sonar", "locomotion", "light"])
    ap.add_argument("--room")
    ap.add_argument("--seed", default="1")
    ap.add_argument("--speed", help="sonar: x real time, 0 = unpaced (default 1)")
    ap.add_argument("--until", help="sonar: stop after this many virtual seconds")
    ap.add_argument("--sonar", help="sonar: model (behavioural, default) or firmware (the 8051 core)")
    ap.add_argument("--image", help="sonar: an Intel HEX image for the 8051 core (implies --sonar firmware)")
    ap.add_argument("--bus", help="locomotion, light: the socket path to listen on")
    ap.add_argument("--once", action="store_true", help="locomotion, light: exit after one client")
    ap.add_argument("--ldr", help="light: LDR divider volts, left,right (default 2.5,2.5)")
    ap.add_argument("--faults", help="a fault file (INTERFACES §4)")
    ap.add_argument("--events", help="write protocol events to this file (default: stderr)")
    ap.add_argument("--max-events", default=str(MAX_EVENTS), help="events written, the rest counted")
    args = ap.parse_args(argv)
    for opt, boards in ONLY.items():
        if getattr(args, opt[2:]) not in (None, False) and args.board not in boards:
            raise ConfigError(f"{opt}: not an option of the {args.board} board (only {', '.join(boards)})")
    return args


def configure(args) -> RunConfig:
    cfg = RunConfig(room=args.room or "empty", seed=integer("--seed", args.seed, 0, SEED_MAX), faults=None)
    args.max_events = integer("--max-events", args.max_events, 0, 10**9)
    args.speed = 1.0 if args.speed is None else speed_factor("--speed", args.speed)
    if args.until is not None:
        args.until = finite_number("--until", args.until, UNTIL_MIN_S, UNTIL_MAX_S, "(virtual seconds)")
    args.ldr = args.ldr or "2.5,2.5"
    if args.faults:
        from wire.config import from_variables
        cfg.faults = from_variables({"FAULTS": args.faults}).faults
    if args.sonar or args.image:
        from wire.config import from_variables
        board = from_variables({"SONAR": args.sonar, "SONAR_IMAGE": args.image})
        cfg.sonar, cfg.sonar_image = board.sonar, board.sonar_image
    if args.board != "sonar":
        if not args.bus:
            raise ConfigError(f"{args.board}: --bus PATH is required")
        bus_path(args.bus)
    return cfg


def _events_file(path: str | None):
    if path is None:
        return sys.stderr
    try:
        return open(path, "w")
    except OSError as exc:
        raise ConfigError(f"--events={path!r}: {exc.strerror}") from None


def main(argv=None) -> int:
    from wire.console import survive_closed_output
    survive_closed_output()              # a reader that closed our output must not end the serving
    signal.signal(signal.SIGTERM, _raise_stop)
    signal.signal(signal.SIGINT, _raise_stop)
    server = None
    try:
        args = parse(argv)
        cfg = configure(args)
        if args.board == "sonar":
            from world.room import RoomError, load_room
            try:
                room = load_room(cfg.room)
            except RoomError as exc:
                raise ConfigError(str(exc)) from None
            serve_sonar(cfg, room, args.speed, args.until, EventLog(_events_file(args.events), args.max_events))
        else:
            make_host = _bus_host(cfg, args)
            server = BusServer(make_host, args.bus, EventLog(_events_file(args.events), args.max_events))
            server.serve(args.once)
    except ConfigError as exc:
        say(str(exc))
        return 2
    except (_Stop, BrokenPipeError):
        pass
    finally:
        if server is not None:
            server.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
