"""The five hosts: what each process of a run holds, and its part of one quantum.

A host is transport-free: `wire.inproc` calls them directly (tests), `wire.proc` puts each in its
own OS process behind channels. Both drive them in the same fixed order, so both give the same run.
Per quantum [t0, t1):
  world      begin(): hands out encoder counts (locomotion), LDR volts (light), the sonar frames of
             the previous quantum (controller); steps physics t0 -> t1 with the motor inputs the
             locomotion board reported for the previous quantum; then answers sonar pings.
  sonar      runs its firmware to t1 (pings the world when a group's INIT rises), reports frames.
  controller feeds last quantum's frames to its UART, runs the kernel to t1 (every ISA cycle goes to
             the board that decodes it), then ends the quantum on every board.
  boards     apply each cycle at its own time, run to t1 at the end, report (locomotion: PWM/SIGN).
"""
from __future__ import annotations

from pathlib import Path

from emulators import platform as platform_mod
from wire import messages as m
from wire.events import EventSink
from wire.faults import FaultSet, data_faults
from wire.sched import MS, S, Scheduler
from wire.trace import BusTrace, serial_line
from wire.vcd import PinLog

TRAJECTORY_PERIOD_NS = 100 * MS
ENCODER_STEP_NS = MS           # the encoders reach the HCTLs at this resolution


class Clock:
    """A bare virtual clock for hosts whose time is not a Scheduler's."""

    def __init__(self):
        self.now = 0


# --------------------------------------------------------------------------------------- world
class WorldHost:
    name = "world"

    def __init__(self, cfg, room):
        from world.world import World
        self.cfg = cfg
        self.room = room
        self.world = World(room, seed=cfg.seed, start=cfg.start, sensor7_deg=cfg.sensor7)
        self.clock = Clock()
        self.events = EventSink(self.clock, self.name)
        self.faults = FaultSet.from_config(cfg, self.events)
        self._slipped = [0, 0]              # encoder counts lost to `slip` faults, per wheel
        self._slip = self.faults.wires("encoder-left", "encoder-right")
        self.motors = ((0, 0), (0, 0))
        self.behaviour = "none"
        self.trajectory: list[tuple] = []
        self.pings = 0
        self.sonar_next: int | None = 0     # the sonar board's next event; it is ticked only then
        self._counts = [self.world.encoder_counts()]
        self._sample(0)

    def encoders(self) -> bytes:
        """The encoder counts of the quantum just stepped: at t0, then after each physics ms."""
        return b"".join(m.COUNTS.pack(*c) for c in self._counts)

    def ldr(self) -> tuple[float, float]:
        return self.world.ldr_volts()

    def step(self, t0: int, t1: int) -> None:
        """Physics t0 -> t1 with the PWM/SIGN of the previous quantum (the one quantum of latency
        between the HCTLs and the motors), keeping the counts at every millisecond on the way."""
        self.world.set_motor_inputs(*self._motor_faults(t0))
        self._counts = [self._reported(self.world.encoder_counts())]
        for t in range(t0, t1, ENCODER_STEP_NS):
            before = self.world.encoder_counts() if self._slip else None
            self.world.step(ENCODER_STEP_NS)
            if self._slip:
                self._slip_faults(t, before, self.world.encoder_counts())
            self._counts.append(self._reported(self.world.encoder_counts()))
        self.clock.now = t1
        for ev in self.world.drain_events():
            self.events(ev)
        if t1 % TRAJECTORY_PERIOD_NS == 0:
            self._sample(t1)

    def _motor_faults(self, t: int) -> tuple:
        """`stall`: the motor gets no drive (its PWM reaches it as 0) while the fault lasts."""
        motors = list(self.motors)
        for side, wire in enumerate(("motor-left", "motor-right")):
            for lf in self.faults.on(wire, t):
                if motors[side][0]:
                    self.faults.fired(lf, t, pwm=motors[side][0])
                motors[side] = (0, motors[side][1])
        return motors

    def _slip_faults(self, t: int, before, counts) -> None:
        """`slip`: in a slipping millisecond the wheel's count does not advance."""
        for side, wire in enumerate(("encoder-left", "encoder-right")):
            moved = counts[side] - before[side]
            for lf in self.faults.on(wire, t):
                if moved and self.faults.hit(lf):
                    self._slipped[side] += moved
                    self.faults.fired(lf, t, counts_lost=moved)
                    break

    def _reported(self, counts) -> tuple[int, int]:
        """The counts the encoders give the HCTLs (less what slipped)."""
        return counts[0] - self._slipped[0], counts[1] - self._slipped[1]

    def _sample(self, t: int) -> None:
        x, y, h = self.world.pose()
        h = (h + 180.0) % 360.0 - 180.0
        self.trajectory.append((t / S, x, y, h, self.behaviour))

    def ping(self, indices: list[int]) -> list[list[int]]:
        self.pings += 1
        echoes = self.world.ping(list(indices))
        live = self.faults.on("sonar-echo", self.clock.now)
        return self._echo_faults(live, indices, echoes) if live else echoes

    def _echo_faults(self, live, indices, echoes) -> list[list[int]]:
        """Echo faults, each reading drawn once per fault: what each receiver hears instead."""
        out = [list(e) for e in echoes]
        for lf in live:
            act = self.ECHO_FAULTS[lf.fault.kind]
            for k, transducer in enumerate(indices):
                if self.faults.hit(lf):
                    out[k] = act(self, lf, k, transducer, indices, echoes, out[k])
        return out

    def _no_echo(self, lf, k, transducer, indices, echoes, heard) -> list[int]:
        """The module hears nothing this ping."""
        self.faults.fired(lf, self.clock.now, transducer=transducer)
        return []

    def _crosstalk(self, lf, k, transducer, indices, echoes, heard) -> list[int]:
        """The module also hears the first echo of another transducer fired with it."""
        others = [j for j in range(len(indices)) if j != k and echoes[j]]
        if not others:
            return heard
        j = others[int(lf.rng.integers(0, len(others)))]
        self.faults.fired(lf, self.clock.now, transducer=transducer, from_transducer=indices[j])
        return sorted(heard + [echoes[j][0]])

    def _ghost(self, lf, k, transducer, indices, echoes, heard) -> list[int]:
        """An extra echo from nothing at range_m (or a random range)."""
        r = lf.fault.range_m or float(lf.rng.uniform(0.15, 1.5))
        self.faults.fired(lf, self.clock.now, transducer=transducer, range_m=round(r, 3))
        return sorted(heard + [int(2.0 * r / self.world.acoustics.c * 1e9)])

    ECHO_FAULTS = {"no-echo": _no_echo, "crosstalk": _crosstalk, "ghost": _ghost}

    def sonar_due(self, t1: int) -> bool:
        """Does the sonar board have an event before t1? (A stalled board never does.)"""
        return self.sonar_next is not None and self.sonar_next < t1

    def sonar_done(self, payload: bytes) -> bytes:
        """Records when the sonar board next needs a quantum; returns its frames for the controller."""
        nxt = m.NEXT.unpack_from(payload)[0]
        self.sonar_next = None if nxt < 0 else nxt
        return payload[m.NEXT.size:]

    def motors_done(self, payload: bytes) -> None:
        dl, sl, dr, sr = m.MOTORS.unpack(payload)
        self.motors = ((dl, sl), (dr, sr))

    def controller_done(self, status: dict | None) -> dict | None:
        if status and "behaviour" in status:
            self.behaviour = status["behaviour"]
        return status

    def stats(self) -> dict:
        x, y, h = self.world.pose()
        return {"collisions": self.world.collisions,
                "distance_travelled_m": round(self.world.distance_travelled_m, 4),
                "final_pose": [round(x, 4), round(y, 4), round(h, 2)], "pings": self.pings,
                "faults": self.faults.counts()}

    def write_files(self, out: Path) -> None:
        with open(out / "trajectory.csv", "w") as fh:
            fh.write("t,x,y,heading_deg,behaviour\n")
            for t, x, y, h, b in self.trajectory:
                fh.write(f"{t:.1f},{x:.4f},{y:.4f},{h:.2f},{b}\n")


# --------------------------------------------------------------------------------------- boards
class BoardHost:
    """A board on the ISA bus: applies each cycle at its own virtual time."""

    name = ""

    def __init__(self, cfg):
        self.cfg = cfg
        self.sched = Scheduler()
        self.events = EventSink(self.sched, self.name)
        self.pins = PinLog(self.sched, enabled=cfg.trace and cfg.vcd, prefix=self.pin_scope)
        self.board = self._make_board()
        self.faults = FaultSet.from_config(cfg, self.events)
        self.reads = self.writes = 0

    def cycle_write(self, address: int, value: int, t: int) -> None:
        self.sched.run_until(t)
        self.writes += 1
        self.board.io_write(address, value)

    def cycle_read(self, address: int, t: int) -> int:
        self.sched.run_until(t)
        self.reads += 1
        return self.board.io_read(address) & 0xFF

    def end_quantum(self, t1: int) -> None:
        self.sched.run_until(t1)

    def stats(self) -> dict:
        s = {"reads": self.reads, "writes": self.writes,
             "protocol_events": self.events.counts.get("protocol", 0), "faults": self.faults.counts()}
        s.update(self.board.stats())
        return s

    def write_files(self, out: Path) -> None:
        pass


class LocomotionHost(BoardHost):
    name = "locomotion-board"
    pin_scope = "locomotion."

    PORT_WIRES = {"ppi1-porta": ("ppi1", "A"), "ppi1-portb": ("ppi1", "B"),
                  "ppi1-portc": ("ppi1", "C"), "ppi2-portc": ("ppi2", "C")}

    def __init__(self, cfg):
        super().__init__(cfg)
        for wire, (ppi, port) in self.PORT_WIRES.items():
            for lf in self.faults.live.get(wire, ()):
                self._schedule_stuck(lf, ppi, port)
        self.board.on_line_fault = self._line_fault_fired

    def _make_board(self):
        from emulators.boards.locomotion import LocomotionBoard
        return LocomotionBoard(self.sched, self.events, on_pin=self.pins.log if self.pins.enabled else None)

    def _schedule_stuck(self, lf, ppi: str, port: str) -> None:
        """A `stuck-bit` on a port line: the net is held from `start` to the end of its window."""
        f = lf.fault
        self.sched.schedule_at(f.start_ns, lambda: self.board.stick(ppi, port, f.bit, f.value))
        if f.end_ns is not None:
            self.sched.schedule_at(f.end_ns, lambda: self.board.unstick(ppi, port, f.bit))

    def _line_fault_fired(self, wire: str, before: int, after: int) -> None:
        for lf in self.faults.on(wire, self.sched.now):
            if (before ^ after) >> lf.fault.bit & 1:
                self.faults.fired(lf, self.sched.now, before=before, line=after)

    def begin(self, t0: int, payload: bytes) -> None:
        """The world has already stepped this quantum: its counts at t0, t0 + 1 ms, ... reach the
        encoder inputs at those times, so the HCTLs' 4.096 ms samples see the wheels exactly."""
        self.sched.run_until(t0)
        for i in range(0, len(payload) - m.COUNTS.size, m.COUNTS.size):
            left, right = m.COUNTS.unpack_from(payload, i)
            self.sched.schedule_at(t0 + (i // m.COUNTS.size) * ENCODER_STEP_NS,
                                   lambda l=left, r=right: self.board.set_encoders(l, r))
        self.sched.run_until(t0)

    def done(self) -> bytes:
        """PWM/SIGN for the world; an unplugged board drives nothing (counted by the bus master)."""
        out = self.board.motor_outputs()
        if self.faults.on("board-locomotion", self.sched.now):
            return m.MOTORS.pack(0, out["left"][1], 0, out["right"][1])
        return m.MOTORS.pack(*out["left"], *out["right"])


class LightHost(BoardHost):
    """The light board takes no part in the quanta: it wakes for its own bus cycles only, and asks
    the world for the LDR voltages when a write starts a conversion (the ADC samples then)."""

    name = "light-board"
    pin_scope = "light.adc."

    def __init__(self, cfg, ldr_source):
        self.ldr_source = ldr_source       # callable() -> (left_v, right_v) from the world now
        super().__init__(cfg)

    def _make_board(self):
        from emulators.boards.light import LightBoard
        return LightBoard(self.sched, self.events, on_pin=self.pins.log if self.pins.enabled else None)

    def cycle_write(self, address: int, value: int, t: int) -> None:
        self.board.set_ldr_volts(*self.ldr_source())
        super().cycle_write(address, value, t)

    def cycle_read(self, address: int, t: int) -> int:
        """The ADC's output byte, with `adc-data` faults on its data lines."""
        return data_faults(self.faults, "adc-data", super().cycle_read(address, t), t)

    def end_quantum(self, t1: int) -> None:
        """Nothing to do: the ADC's own events run when the next cycle brings the board up to time."""


class SonarHost:
    """The sonar board: firmware + Polaroid modules + UART TX; frames leave on the sonar line."""

    name = "sonar-board"

    def __init__(self, cfg, ping, line_out=None):
        from emulators.boards.sonar import SonarBoard
        self.cfg = cfg
        self.sched = Scheduler()
        self.events = EventSink(self.sched, self.name)
        self._ping = ping
        self.line_out = line_out           # callable(bytes) writing to the pty, or None
        self.frames: list[tuple[int, int, int]] = []
        self.pins = PinLog(self.sched, enabled=cfg.trace and cfg.vcd, prefix="sonar.")
        self.faults = FaultSet.from_config(cfg, self.events)
        self._line_wired = self.faults.wires("sonar-serial", "board-sonar")
        self._insert = None                # (fault, byte) of an `insert-byte` waiting for an idle slot
        self._t0 = self._t1 = self._line_free = self._bit_ns = 0
        self.board = SonarBoard(self.sched, self.events, ping=ping, tx=self._tx,
                                on_pin=self.pins.log if self.pins.enabled else None)
        self.board.start()

    def _tx(self, t_start: int, byte: int, bit_ns: int) -> None:
        self.frames.append((t_start, bit_ns, byte))

    def run(self, t0: int, t1: int) -> None:
        self.sched.run_until(t0)
        self.sched.run_until(t1)
        self._t0, self._t1 = t0, t1

    def done(self) -> bytes:
        """The quantum's frames, after the time of the board's next event (-1: none, it is stalled)."""
        frames, self.frames = self.frames, []
        if self._line_wired:
            frames = self._line_faults(frames)
        for t, bit_ns, byte in frames if self.pins.enabled else ():
            self.pins.frame("TXD", t, bit_ns, byte)
        if self.line_out is not None and frames:
            self.line_out(bytes(b for _, _, b in frames))
        nxt = self.sched.next_time()
        return m.NEXT.pack(-1 if nxt is None else nxt) + m.pack_frames(frames)

    def _line_faults(self, frames: list[tuple[int, int, int]]) -> list[tuple[int, int, int]]:
        """Byte faults between the board's transmitter and the line (so the pty carries them)."""
        out = []
        for t, bit_ns, byte in frames:
            self._bit_ns = bit_ns
            self._place_insert(out, t)
            sent = self._frame_faults(t, byte)
            if sent is not None:
                out.append((t, bit_ns, sent))
            self._line_free = t + 10 * bit_ns
        self._place_insert(out, self._t1)
        return out

    def _place_insert(self, out: list, until: int) -> None:
        """A pending `insert-byte` goes out in the first idle byte slot that ends before `until`."""
        if self._insert is None:
            return
        start = max(self._line_free, self._t0)
        if until - start >= 10 * self._bit_ns:
            lf, extra = self._insert
            out.append((start, self._bit_ns, extra))
            self.faults.fired(lf, start, inserted=extra)
            self._line_free = start + 10 * self._bit_ns
            self._insert = None

    def _frame_faults(self, t: int, byte: int) -> int | None:
        """The byte as it leaves the board (None: it never does)."""
        fs = self.faults
        for lf in fs.on("board-sonar", t):
            fs.fired(lf, t, byte=byte)
            return None
        for lf in fs.on("sonar-serial", t):
            kind, before = lf.fault.kind, byte
            if kind == "drop-byte" and fs.hit(lf):
                fs.fired(lf, t, byte=byte)
                return None
            if kind == "bit-flip":
                for b in range(8):
                    if fs.hit(lf):
                        byte ^= 1 << b
            elif kind == "burst" and fs.hit(lf):
                first = int(lf.rng.integers(0, 9 - lf.fault.length))
                byte ^= ((1 << lf.fault.length) - 1) << first
            elif kind == "insert-byte" and self._insert is None and fs.hit(lf):
                self._insert = (lf, int(lf.rng.integers(0, 256)))     # sent in the next idle slot
            if byte != before:
                fs.fired(lf, t, byte=before, sent=byte)
        return byte

    def stats(self) -> dict:
        return {**self.board.stats(), "faults": self.faults.counts()}

    def write_files(self, out: Path) -> None:
        pass


# --------------------------------------------------------------------------------------- controller
class BusMaster:
    """The CPU module's ISA bus: decodes each address to the board that claims it (74HCT138)."""

    def __init__(self, targets: dict, trace: BusTrace, platform: dict | None = None,
                 faults: FaultSet | None = None):
        plat = platform or platform_mod.load()
        self.floating = plat["isa"]["floating_value"]
        self.decode = {}
        self.board_of = {}
        for seg in plat["isa"]["segments"]:
            for a in range(seg["base"], seg["base"] + seg["size"]):
                self.decode[a] = targets.get(seg["board"])
                self.board_of[a] = "board-" + seg["board"].removesuffix("-board")
        wired = faults is not None and faults.wires("isa-bus", *set(self.board_of.values()))
        self.faults = faults if wired else None
        self.targets = [t for t in targets.values() if t is not None]
        self.trace = trace
        self.reads = self.writes = 0
        self.writes_by_address: dict[int, int] = {}

    def read(self, address: int, t: int) -> int:
        target = self.decode.get(address)
        if self.faults is not None and not self._reaches(address, t):
            target = None
        value = target.cycle_read(address, t) if target is not None else self.floating
        if self.faults is not None:
            value = data_faults(self.faults, "isa-bus", value, t, address=f"0x{address:03X}", read=True)
        self.reads += 1
        self.trace.cycle(t, address, value, True)
        return value

    def write(self, address: int, value: int, t: int) -> None:
        target = self.decode.get(address)
        if self.faults is not None:
            value = data_faults(self.faults, "isa-bus", value, t, address=f"0x{address:03X}", read=False)
            if not self._reaches(address, t):
                target = None
        if target is not None:
            target.cycle_write(address, value, t)
        self.writes += 1
        self.writes_by_address[address] = self.writes_by_address.get(address, 0) + 1
        self.trace.cycle(t, address, value, False)

    def end_quantum(self, t1: int) -> None:
        for target in self.targets:
            target.end_quantum(t1)

    def _reaches(self, address: int, t: int) -> bool:
        """False when the cycle never gets to a board: `drop-cycle`, or the board `unplug`ged."""
        fs = self.faults
        for lf in fs.on(self.board_of.get(address, ""), t):
            fs.fired(lf, t, address=f"0x{address:03X}")
            return False
        for lf in fs.on("isa-bus", t):
            if lf.fault.kind == "drop-cycle" and fs.hit(lf):
                fs.fired(lf, t, address=f"0x{address:03X}")
                return False
        return True



class ControllerHost:
    """The CMi586 CPU module: COM2 16550, ISA bus master, and the thesis program on its kernel."""

    name = "controller"

    def __init__(self, cfg, room, out_dir: Path | None, targets: dict, line_in=None):
        from controller.blackboard import Blackboard
        from controller.kernel import Kernel
        from controller import program
        from emulators.chips.uart16550 import Uart16550
        plat = platform_mod.load()
        self.cfg = cfg
        self.sched = Scheduler()
        self.events = EventSink(self.sched, self.name)
        self.line_in = line_in             # callable(n) -> n bytes read from the pty, or None
        self.com2_base = plat["cpu"]["com2_base"]
        self.uart = Uart16550(self.sched, self.events, clock_hz=plat["cpu"]["com2_clock_hz"],
                              on_rx_char=self._rx_char)
        trace_on = cfg.trace and out_dir is not None
        self.bus_trace = BusTrace(out_dir / f"bus.{cfg.bus_format}" if trace_on else None)
        self.serial_log = open(out_dir / "serial.log", "w") if trace_on else None
        self.pins = PinLog(self.sched, enabled=trace_on and cfg.vcd, prefix="controller.com2.")
        self.faults = FaultSet.from_config(cfg, self.events)
        self._uart_faults = [lf for lf in self.faults.live.get("sonar-serial", ())
                             if lf.fault.kind in ("break", "baud-drift")]
        self._line_t = 0
        self.bus = BusMaster(targets, self.bus_trace, plat, self.faults)
        self.packets: list[tuple] = []
        self.line_bytes = 0
        self.bb = Blackboard()
        self.bb.report = self.events
        self.bb.on_packet = self._packet
        self.kernel = Kernel(self, tick_hz=200, io_cycle_ns=plat["isa"]["cycle_ns"])
        params = {"seed": cfg.seed, "out_dir": str(out_dir) if out_dir else None, "dest": cfg.dest,
                  "map": cfg.map_path, "defuzz": cfg.defuzz,
                  # the robot is told where it starts and where to go, as the thesis's operator did
                  "target": cfg.target or room.target, "start": cfg.start or room.start,
                  **cfg.extra}                  # behaviour options for experiments (e.g. fuzzy_rules)
        self.kernel.start(lambda k: program.main(k, self.bb, cfg.mission, params))
        self._behaviour = None
        self._result_sent = False

    # the port space the program sees through inportb/outportb
    def inportb(self, port: int, t: int) -> int:
        port &= 0x3FF
        if self.com2_base <= port < self.com2_base + 8:
            self.sched.run_until(t)
            return self.uart.read(port - self.com2_base)
        return self.bus.read(port, t)

    def outportb(self, port: int, value: int, t: int) -> None:
        port &= 0x3FF
        value &= 0xFF
        if self.com2_base <= port < self.com2_base + 8:
            self.sched.run_until(t)
            self.uart.write(port - self.com2_base, value)
        else:
            self.bus.write(port, value, t)

    def _rx_char(self, t: int, byte: int, errors) -> None:
        if self.serial_log is not None and errors:
            self.serial_log.write(serial_line(t, byte, "rx " + ",".join(sorted(errors))))

    def _packet(self, t_s: float, distances) -> None:
        self.packets.append((round(t_s, 6), *list(distances)[:9]))

    def begin(self, t0: int, frames: list[tuple[int, int, int]]) -> None:
        self.sched.run_until(t0)
        if frames and self.line_in is not None:
            data = self.line_in(len(frames))
            frames = [(t, bit, b) for (t, bit, _), b in zip(frames, data)]
        if self._uart_faults:
            self._breaks(t0)
        for t, bit, byte in frames:
            self.line_bytes += 1
            if self.serial_log is not None:
                self.serial_log.write(serial_line(t, byte))
            bit = self._drift(t, bit) if self._uart_faults else bit
            if self.pins.enabled:
                self.pins.frame("SIN", t, bit, byte)
            self.uart.rx_frame(t, byte, bit)

    def _drift(self, t: int, bit_ns: int) -> int:
        """`baud-drift`: the board's bit clock is off by `percent`; the 16550 samples on its own."""
        for lf in self.faults.on("sonar-serial", t):
            if lf.fault.kind == "baud-drift":
                self.faults.fired(lf, t, bit_ns=bit_ns)
                return int(round(bit_ns * (1 + lf.fault.percent / 100)))
        return bit_ns

    def _breaks(self, t0: int) -> None:
        """`break`: SIN held at space over the whole window, given to the 16550 with the frames of
        the quantum where it begins (it decides a quantum behind the line, as for every frame)."""
        for lf in self._uart_faults:
            f = lf.fault
            start = f.start_ns
            if f.kind == "break" and self._line_t <= start < t0:
                self.uart.line_break(start, f.end_ns - start)
                self.faults.fired(lf, start, duration_s=f.duration)
        self._line_t = t0

    def run(self, t1: int) -> None:
        self.kernel.run_until(t1)
        self.sched.run_until(t1)
        self.bus.end_quantum(t1)
        self.bus_trace.flush()

    def status(self) -> dict:
        st = {}
        if self.bb.active_behaviour != self._behaviour:
            self._behaviour = st["behaviour"] = self.bb.active_behaviour
        if self.bb.mission_result is not None and not self._result_sent:
            self._result_sent = True
            st["result"] = list(self.bb.mission_result)
        return st

    def stats(self) -> dict:
        rejected = self.events.counts.get("packet-rejected", 0)
        by_addr = {f"0x{a:03X}": n for a, n in sorted(self.bus.writes_by_address.items())}
        return {"reads": self.bus.reads, "writes": self.bus.writes, "writes_by_address": by_addr,
                "line_bytes": self.line_bytes,
                "packets_accepted": len(self.packets), "packets_rejected": rejected,
                "map": self.bb.map_nodes(), "navigation": self.bb.navigation,
                "mission_result": list(self.bb.mission_result) if self.bb.mission_result else None,
                "uart_protocol_events": self.events.counts.get("protocol", 0),
                "faults": self.faults.counts()}

    def write_files(self, out: Path) -> None:
        self.bus_trace.close()
        if self.serial_log is not None:
            self.serial_log.close()
            self.serial_log = None
        with open(out / "sonar.csv", "w") as fh:
            fh.write("t," + ",".join(f"d{i}" for i in range(9)) + "\n")
            for row in self.packets:
                fh.write(",".join(str(v) for v in row) + "\n")
