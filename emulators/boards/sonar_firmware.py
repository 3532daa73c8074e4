"""Sonar ranging board with its firmware executed: an AT89C55 core (emulators/chips/mcs51) running
an Intel HEX image (by default emulators/firmware/sonar.ihx, the App. 3 listing compiled by SDCC),
its port pins wired by platform.toml [sonar] to three Polaroid 6500 modules and nine transducer
gates, its serial port's mode-1 frames going out through `tx` as the behavioural board's do
(emulators/boards/sonar.py: same constructor, `start`, `pins`, `stats`, `snapshot`).

Pins: INITn and BINHn are P0 bits (open-drain, the thesis's pull-ups make a 1 latch read high):
a module's input follows its port latch. ECHOn (open collector with pull-up) drives its P1 pin:
low pulls the pin low, high releases it. A gate pin high switches its transducer onto its module.

Time: machine cycle c of the core is virtual time reset + ceil(c * 12e9 / crystal_hz) ns (as in the
behavioural board). The core runs ahead of the scheduler only while nothing it reads can change:
up to the next scheduled event (an echo, a frame, the ping below) it executes, stopping after
each instruction that changes a port latch or writes SBUF; the board applies that output at its
cycle's time, then lets the core go on. An echo edge first brings the core up to its time.

Ping policy [choice]: the world is asked what the receivers hear once per firing, `PING_GATHER_NS`
(100 us) after the first INIT of the firing rose, for every module whose INIT rose by then, each
with the transducers its gates switch in (the listing raises INIT1-3 in three consecutive
instructions). The modules are deaf for at least 0.89 ms after INIT (ringing), so no echo is lost
by asking that late. A module with no gate on fires into nothing (it hears nothing: event
`no-transducer`); with several gates on, it hears all of them (event `transducers-in-parallel`).

Faults of the firmware (running into unprogrammed flash, the undefined opcode A5H) are a protocol
event with the PC; the board stops there. A firmware that polls with nothing left that could end
the loop (a module that never echoes: the listing has no timeout) is reported once ("echo-wait-
stalled" naming the silent modules, or "firmware-idle") and the board has no next event until a
pin changes.
"""
from __future__ import annotations

from pathlib import Path

from emulators.boards.sonar import GROUPS, MODULES, PACKET_LEN, _parse_pin, sonar_section
from emulators.chips.mcs51 import FAULT, IDLE, LIMIT, NEVER, OUTPUT, load_hex
from emulators.chips.mcs51.compiled import make_core
from emulators.chips.polaroid6500 import Polaroid6500

WIRE = "sonar-firmware"
NS_PER_S = 1_000_000_000
CLOCKS_PER_CYCLE = 12
PING_GATHER_NS = 100_000
DEFAULT_IMAGE = Path(__file__).resolve().parents[1] / "firmware" / "sonar.ihx"


class SonarFirmwareBoard:
    """The AT89C55 board running a firmware image. `ping` asks the world for echoes; `tx`
    receives each byte on the line (start time ns, byte, bit time ns)."""

    def __init__(self, sched, events, ping, tx, platform: dict | None = None, *, image=None,
                 on_pin=None, module_options: dict | None = None, skip_polling: bool = True,
                 core: str | None = None):
        self.sched = sched
        self.events = events
        self.ping = ping
        self.tx = tx
        self.on_pin = on_pin
        self._load_wiring(platform)
        self.image_path = Path(image) if isinstance(image, (str, Path)) else DEFAULT_IMAGE
        program = load_hex(self.image_path) if image is None or isinstance(image, (str, Path)) else image
        # the compiled core (compiled.py) unless `core`/MCS51_CORE say python or it cannot be
        # built; skip_polling=False: the Python core, every instruction dispatched one by one
        self.core = make_core(program, core=core, protocol=self._core_event, skip_polling=skip_polling)
        self.core.on_tx = self._frame
        self._ns_num, self._ns_den = CLOCKS_PER_CYCLE * NS_PER_S, self.crystal_hz
        opts = module_options or {}
        self.modules = {m: Polaroid6500(sched, events, name=f"module{m}",
                                        on_echo=self._echo_handler(m), **opts) for m in MODULES}
        self._handle = None
        self._ping_handle = None
        self._stepping = False
        self.reset()

    # ---- wiring (platform.toml [sonar]) --------------------------------------------------------
    def _load_wiring(self, platform: dict | None) -> None:
        sonar, self.crystal_hz = sonar_section(platform)
        self.gates = {}                                  # (port, bit) -> (module, transducer, net)
        for tr in sonar["transducers"]:
            m, g = int(tr["module"]), int(tr["group"])
            if m not in MODULES or g not in GROUPS:
                raise ValueError(f"sonar wiring: transducer {tr} has a bad module/group")
            self.gates[_parse_pin(tr["gate"])] = (m, int(tr["index"]), tr["name"])
        if len(self.gates) != 9:
            raise ValueError("sonar wiring: need nine transducers on nine gate pins")
        self.module_pins = {}                            # module -> {"INIT": (port, bit), ...}
        for mod in sonar["modules"]:
            self.module_pins[int(mod["module"])] = {k: _parse_pin(mod[k]) for k in ("INIT", "ECHO", "BINH")}
        if set(self.module_pins) != set(MODULES):
            raise ValueError("sonar wiring: need modules 1, 2 and 3")
        self._inputs = {}                                # output pin -> (module, "INIT"/"BINH")
        for m, pins in self.module_pins.items():
            for sig in ("INIT", "BINH"):
                self._inputs[pins[sig]] = (m, sig)

    # ---- time on the machine-cycle grid ------------------------------------------------------
    def cycle_ns(self, cycle: int) -> int:
        return self._reset_ns + -(-cycle * self._ns_num // self._ns_den)

    def first_cycle_at(self, t_ns: int) -> int:
        """The first cycle that begins at or after t_ns (its reads see what happened at t_ns)."""
        c = (t_ns - self._reset_ns) * self._ns_den // self._ns_num
        while self.cycle_ns(c) < t_ns:
            c += 1
        while c > 0 and self.cycle_ns(c - 1) >= t_ns:
            c -= 1
        return c

    # ---- reset / start -----------------------------------------------------------------------
    def reset(self) -> None:
        self.sched.cancel(self._handle)
        self.sched.cancel(self._ping_handle)
        self._handle = self._ping_handle = None
        self._epoch = getattr(self, "_epoch", 0) + 1
        self._reset_ns = self.sched.now
        self.core.reset()
        for module in self.modules.values():
            module.reset()
        for m, pins in self.module_pins.items():         # ECHO low after power-up: pin pulled low
            self.core.set_pin(*pins["ECHO"], 0)
        self._latch = [0xFF] * 4
        self._fired: list[int] = []                      # modules whose INIT rose, awaiting the ping
        self._idle_reported = False
        self._tail = b""                                 # the last bytes sent (packet detection)
        self.counts = {"packets_sent": 0, "bytes_sent": 0, "groups_fired": 0, "faults": 0}
        self.last_packet = b""
        self.last_distances: list[int] = []
        self._bit_ns = None

    def start(self) -> None:
        """Power-on reset now; the core runs from the reset vector."""
        self.reset()
        self._step()

    # ---- introspection -----------------------------------------------------------------------
    @property
    def pins(self) -> dict:
        out = {}
        for m, mod in self.modules.items():
            out[f"INIT{m}"], out[f"BINH{m}"], out[f"ECHO{m}"] = mod.INIT, mod.BINH, mod.ECHO
        for (port, bit), (_, _, net) in sorted(self.gates.items(), key=lambda kv: kv[1][1]):
            out[net] = (self._latch[port] >> bit) & 1
        return out

    @property
    def stalled(self) -> bool:
        return self._handle is None and self.core.halted is None and self._idle_reported

    def snapshot(self) -> dict:
        return {"core": self.core.snapshot(), "pins": self.pins, "stalled": self.stalled,
                "modules": {m: mod.snapshot() for m, mod in self.modules.items()}}

    def stats(self) -> dict:
        skip = self.core.skipper.counts if self.core.skipper else {}
        return {**self.counts, "stalled": self.stalled, "halted": self.core.halted,
                "last_packet": self.last_packet.decode("ascii", "replace"),
                "last_distances": list(self.last_distances), "bit_ns": self._bit_ns,
                "cycles": self.core.cycles, "pc": self.core.pc, "image": str(self.image_path),
                "skipped_cycles": skip.get("skipped_cycles", 0)}

    # ---- running the core --------------------------------------------------------------------
    def _step(self) -> None:
        """Apply the core's due outputs, then run it to its next output or the next event."""
        self._handle = None
        self._stepping = True
        try:
            self._run_core()
        finally:
            self._stepping = False

    def _run_core(self) -> None:
        core = self.core
        while True:
            self._apply_outputs()
            nxt = self.sched.next_time()
            verdict = core.run(NEVER if nxt is None else self.first_cycle_at(nxt))
            if verdict == OUTPUT:
                t = self.cycle_ns(core.cycles)
                if t <= self.sched.now:
                    continue
                self._handle = self.sched.schedule_at(t, self._step)
            elif verdict == LIMIT:
                self._handle = self.sched.schedule_at(nxt, self._step)
            elif verdict == IDLE:
                self._report_idle()
            elif verdict == FAULT:
                self._report_fault()
            return

    def _catch_up(self) -> None:
        """Bring the core up to now before an input changes (it is only ever behind while it
        polls with nothing to change; any output it made is already applied)."""
        if self.core.halted:
            return
        verdict = self.core.run(self.first_cycle_at(self.sched.now))
        if verdict == OUTPUT:                            # cannot happen before an input change
            self._apply_outputs()

    def _apply_outputs(self) -> None:
        core = self.core
        for cycle, port, latch in core.outputs:
            old, self._latch[port] = self._latch[port], latch
            for bit in range(8):
                if (old ^ latch) >> bit & 1:
                    self._pin_changed(port, bit, (latch >> bit) & 1)
        core.outputs.clear()

    def _pin_changed(self, port: int, bit: int, level: int) -> None:
        gate = self.gates.get((port, bit))
        if gate is not None and self.on_pin is not None:
            self.on_pin(gate[2], level)
        wired = self._inputs.get((port, bit))
        if wired is None:
            return
        m, sig = wired
        module = self.modules[m]
        if getattr(module, sig) != level and self.on_pin is not None:
            self.on_pin(f"{sig}{m}", level)
        if sig == "INIT":
            module.set_init(level)
            if level:
                self._init_rose(m)
        else:
            module.set_binh(level)

    # ---- firing: the ping --------------------------------------------------------------------
    def _init_rose(self, m: int) -> None:
        self._fired.append(m)
        if self._ping_handle is None:
            self._ping_handle = self.sched.schedule(PING_GATHER_NS, self._ping_fired)

    def _ping_fired(self) -> None:
        self._ping_handle = None
        fired = [m for m in self._fired if self.modules[m].INIT]
        self._fired = []
        if not fired:
            return
        switched = {m: [idx for (port, bit), (mod, idx, _) in sorted(self.gates.items(), key=lambda kv: kv[1][1])
                        if mod == m and (self._latch[port] >> bit) & 1] for m in fired}
        indices = [i for m in fired for i in switched[m]]
        heard = self.ping(indices) if indices else []
        if len(heard) != len(indices):
            raise ValueError(f"sonar ping: want {len(indices)} echo lists for {indices}, got {heard!r}")
        by_index = dict(zip(indices, heard))
        for m in fired:
            if not switched[m]:
                self._protocol("no-transducer", module=m)
            elif len(switched[m]) > 1:
                self._protocol("transducers-in-parallel", module=m, transducers=switched[m])
            self.modules[m].set_echoes(sorted(d for i in switched[m] for d in by_index[i]))
        self.counts["groups_fired"] += 1

    def _echo_handler(self, m: int):
        port, bit = self.module_pins[m]["ECHO"]

        def on_echo(level: int) -> None:
            if not self._stepping:                   # (inside a step: INIT fell, the core is there)
                self._catch_up()
            self.core.set_pin(port, bit, level)
            if self.on_pin is not None:
                self.on_pin(f"ECHO{m}", level)
            if self._handle is None and not self._stepping and not self.core.halted:
                self._idle_reported = False
                self._handle = self.sched.schedule_at(self.sched.now, self._step)
        return on_echo

    # ---- the serial line ---------------------------------------------------------------------
    def _frame(self, start_cycle: int, byte: int, bit_cycles: int) -> None:
        num = bit_cycles * self._ns_num
        bit_ns = (2 * num + self._ns_den) // (2 * self._ns_den)
        epoch = self._epoch
        self.sched.schedule_at(self.cycle_ns(start_cycle), lambda: self._send(byte, bit_ns, epoch))

    def _send(self, byte: int, bit_ns: int, epoch: int) -> None:
        if epoch != self._epoch:
            return
        self._bit_ns = bit_ns
        self.counts["bytes_sent"] += 1
        self._tail = (self._tail + bytes([byte]))[-PACKET_LEN:]
        if byte == ord("E") and len(self._tail) == PACKET_LEN and self._tail[:1] == b"S":
            self.counts["packets_sent"] += 1
            self.last_packet = self._tail
            digits = self._tail[1:-1]
            if digits.isdigit():
                self.last_distances = [int(digits[i:i + 3]) for i in range(0, 27, 3)]
        self.tx(self.sched.now, byte, bit_ns)

    # ---- events ------------------------------------------------------------------------------
    def _report_idle(self) -> None:
        if self._idle_reported:
            return
        self._idle_reported = True
        silent = [m for m, mod in self.modules.items()
                  if mod.INIT and not mod.ECHO and mod.pending_echo_ns is None]
        if silent:
            transducers = [idx for (port, bit), (mod, idx, _) in self.gates.items()
                           if mod in silent and (self._latch[port] >> bit) & 1]
            self._protocol("echo-wait-stalled", modules=silent, transducers=sorted(transducers),
                           pc=self.core.pc)
        else:
            self._protocol("firmware-idle", pc=self.core.pc)

    def _report_fault(self) -> None:
        what, pc = self.core.halted
        self.counts["faults"] += 1
        self._protocol(what, pc=pc, pc_hex=f"0x{pc:04X}", image=str(self.image_path))

    def _core_event(self, what: str, **detail) -> None:
        self._protocol(what, **detail)

    def _protocol(self, what: str, **detail) -> None:
        if self.events is not None:
            self.events({"kind": "protocol", "wire": WIRE, "what": what, **detail})
