"""The COM2 16550: registers, the listing's init and polling, bit-level reception, TX timing."""

import pytest

from emulators.chips.uart16550 import Uart16550
from wire.events import EventSink
from wire.sched import MS, Scheduler

BIT_2400 = 416_667                      # the sonar board's bit time (INTERFACES / brief)
LSR_IDLE = 0x60                         # THRE + TEMT
DISTANCES = [12, 45, 90, 135, 180, 225, 270, 300, 7]
PACKET = b"S" + b"".join(b"%03d" % d for d in DISTANCES) + b"E"


class Rig:
    """One UART on a fresh scheduler, recording what it reports."""

    def __init__(self, **kw):
        self.sched = Scheduler()
        self.events = EventSink(self.sched, "controller")
        self.rx, self.tx, self.irq = [], [], []
        self.uart = Uart16550(self.sched, self.events, on_intr=lambda t, v: self.irq.append((t, v)),
                              on_rx_char=lambda t, b, e: self.rx.append((t, b, frozenset(e))),
                              on_tx=lambda t, b: self.tx.append((t, b)), **kw)

    def listing_init(self, dll=0x30):
        """`main`'s COM2 sequence (thesis App. 4; robot.md §2)."""
        for off, val in ((1, 0x00), (3, 0x80), (0, dll), (1, 0x00), (3, 0x03), (2, 0xC7), (4, 0x0B)):
            self.uart.write(off, val)

    def send(self, data, t0, bit_ns=BIT_2400, gap_bits=0, quantum=MS, **fmt):
        """Back-to-back frames, each delivered at the start of the next 1 ms quantum."""
        bits = 10 + (fmt.get("parity", "N") != "N") - (8 - fmt.get("data_bits", 8)) + gap_bits
        for j, byte in enumerate(data):
            t = t0 + j * bits * bit_ns
            self.sched.schedule_at((t // quantum + 1) * quantum,
                                   lambda t=t, b=byte: self.uart.rx_frame(t, b, bit_ns, **fmt))

    def whats(self):
        return [e["what"] for e in self.events.events if e["kind"] == "protocol"]

    def lsr(self):
        return self.uart.read(5)


def tick_time(m, dll=0x30):
    """16x tick m of the baud generator restarted at t=0 (the divisor written by listing_init)."""
    return -(-m * dll * 10**9 // 1_843_200)


def stop_sample(t_start, dll=0x30, frame_bits=9):
    """Start seen at the first tick at or after the edge; stop sampled 8 + 16*9 ticks later."""
    m = t_start * 1_843_200 // (dll * 10**9)
    while tick_time(m, dll) < t_start:
        m += 1
    return tick_time(m + 8 + 16 * frame_bits, dll)


def acquire_sonar_data(rig, until_ns, period_ns=5 * MS):
    """The listing's Acquire_Sonar_Data: poll LSR bit 0 every 5 ms, take one byte per poll."""
    state = {"start": False, "sentence": [], "packets": [], "bytes": []}

    def poll():
        if rig.uart.read(5) & 1:
            ch = rig.uart.read(0)
            state["bytes"].append(ch)
            if not state["start"] and ch == ord("S"):
                state["start"] = True
            elif state["start"]:
                state["sentence"].append(ch)
                if len(state["sentence"]) == 28:
                    if ch == ord("E"):
                        text = bytes(state["sentence"][:27]).decode("latin-1")
                        state["packets"].append([int(text[i:i + 3]) for i in range(0, 27, 3)])
                    state["start"], state["sentence"] = False, []
        if rig.sched.now + period_ns <= until_ns:
            rig.sched.schedule(period_ns, poll)

    rig.sched.schedule(period_ns, poll)
    rig.sched.run_until(until_ns)
    return state


# ---- registers -----------------------------------------------------------------------------------
def test_reset_values_of_every_register():
    rig = Rig()
    u = rig.uart
    assert [u.read(off) for off in (1, 2, 3, 4, 5, 6)] == [0x00, 0x01, 0x00, 0x00, 0x60, 0x00]
    u.write(7, 0x5A)
    rig.listing_init()
    u.write(1, 0x0F)
    u.reset()
    assert [u.read(off) for off in (1, 2, 3, 4, 5, 6)] == [0x00, 0x01, 0x00, 0x00, 0x60, 0x00]
    assert u.read(7) == 0x5A                            # SCR is not touched by Master Reset
    assert u.snapshot()["regs"]["DLL"] == 0x30          # nor the divisor latch
    assert u.snapshot()["regs"]["FCR"] == 0x00 and not u.snapshot()["fifo_enabled"]


def test_listing_init_gives_2400_8n1_fifo_trigger_14_and_iir_c1():
    rig = Rig()
    rig.listing_init()
    u = rig.uart
    assert u.baud == 2400.0 and u.frame == "8N1"
    snap = u.snapshot()
    assert snap["fifo_enabled"] and snap["regs"]["FCR"] == 0xC1     # FIFOE + trigger 14
    assert u.read(2) == 0xC1 and u.read(4) == 0x0B and u.read(5) == LSR_IDLE
    assert rig.whats() == []


def test_dlab_banks_offsets_0_and_1():
    rig = Rig()
    u = rig.uart
    u.write(3, 0x80)
    u.write(0, 0x18)
    u.write(1, 0x01)
    assert (u.read(0), u.read(1)) == (0x18, 0x01) and u.divisor == 0x118
    u.write(3, 0x03)
    u.write(1, 0xFF)
    assert u.read(1) == 0x0F                           # IER bits 7-4 read 0
    assert rig.tx == []                                 # DLL/DLM writes do not transmit
    u.write(3, 0x80)
    assert u.read(1) == 0x01                            # DLM unchanged by the IER write


def test_frame_strings_follow_lcr():
    u = Rig().uart
    for lcr, name in ((0x03, "8N1"), (0x1A, "7E1"), (0x0B, "8O1"), (0x2B, "8M1"), (0x3B, "8S1"),
                      (0x04, "5N1.5"), (0x07, "8N2"), (0x00, "5N1")):
        u.write(3, lcr)
        assert u.frame == name


def test_scr_and_status_register_writes():
    rig = Rig()
    u = rig.uart
    u.write(7, 0xA5)
    assert u.read(7) == 0xA5
    u.write(5, 0xFF)
    u.write(6, 0xFF)
    assert u.read(5) == LSR_IDLE and u.read(6) == 0x00
    assert rig.whats() == ["lsr-write", "msr-write"]


# ---- the listing's sonar stream --------------------------------------------------------------------
def test_packet_polled_like_acquire_sonar_data_is_received_exactly():
    rig = Rig()
    rig.listing_init()
    rig.send(PACKET, t0=3 * MS + 123)
    st = acquire_sonar_data(rig, until_ns=300 * MS)
    assert bytes(st["bytes"]) == PACKET
    assert st["packets"] == [DISTANCES]
    assert all(not e for _, _, e in rig.rx) and rig.whats() == []
    assert rig.uart.read(5) == LSR_IDLE


def test_dr_rises_exactly_at_the_stop_bit_sample():
    rig = Rig()
    rig.listing_init()                  # at t=0: the baud generator's ticks start at 0
    t0 = 10 * MS                        # = tick 384 exactly
    rig.sched.schedule_at(t0 + MS, lambda: rig.uart.rx_frame(t0, 0x41, BIT_2400))
    stop = tick_time(384 + 8 + 9 * 16)  # start detected at the edge tick, stop sampled 9.5 bits on
    assert stop == 13_958_334
    rig.sched.run_until(stop - 1)
    assert rig.uart.peek(5) & 1 == 0
    rig.sched.run_until(stop)
    assert rig.uart.peek(5) & 1 == 1 and rig.uart.read(0) == 0x41
    assert rig.rx == [(stop, 0x41, frozenset())]


def test_start_edge_between_ticks_is_seen_at_the_next_16x_tick():
    rig = Rig()
    rig.listing_init()
    t0 = 10 * MS + 1                    # just after tick 384: detected at tick 385
    rig.uart.rx_frame(t0, 0x41, BIT_2400)
    stop = tick_time(385 + 152)
    rig.sched.run_until(stop - 1)
    assert rig.uart.peek(5) & 1 == 0
    rig.sched.run_until(stop)
    assert rig.uart.peek(5) & 1 == 1


def test_frame_delivered_after_its_stop_sample_is_ready_at_once():
    rig = Rig()
    rig.listing_init()
    rig.sched.run_until(20 * MS)
    rig.uart.rx_frame(10 * MS, 0x42, BIT_2400)          # arrives 6 ms after its stop sample
    assert rig.lsr() & 1 and rig.uart.read(0) == 0x42
    assert rig.rx[0][0] == tick_time(384 + 152)         # logged at its own stop-sample time


def test_same_stream_at_4800_gives_framing_errors_and_no_packet():
    rig = Rig()
    rig.listing_init(dll=0x18)
    assert rig.uart.baud == 4800.0
    rig.send(PACKET * 2, t0=3 * MS)
    st = acquire_sonar_data(rig, until_ns=400 * MS)
    assert st["packets"] == []
    assert bytes(b for _, b, _ in rig.rx) != PACKET * 2
    assert sum("FE" in e for _, _, e in rig.rx) >= 10
    assert len(rig.rx) > len(PACKET) * 2                # a faster receiver sees more characters
    assert "framing-error" in rig.whats()


@pytest.mark.parametrize("rx_dll, expected", [
    # spec §2.11's table: sender 2400 8N1, isolated characters, ideal phase (edge on a 16x tick)
    (0x18, {0x41: "06/FE 30", 0x30: "00/BI F8", 0x35: "66/FE 0F", 0x0D: "E6 80", 0x0A: "98 80",
            0x55: "66/FE 33"}),
    (0x0C, {0x41: "78/FE 00/BI F8", 0x30: "00/BI 80", 0x35: "78/FE 3C/FE FE 80",
            0x0D: "78/FE FC 00/BI", 0x0A: "80 78/FE 00/BI", 0x55: "78/FE 3C/FE 1E/FE 0F"}),
])
def test_wrong_baud_reproduces_the_fact_sheet_table(rx_dll, expected):
    for byte, want in expected.items():
        rig = Rig()
        rig.listing_init(dll=rx_dll)
        rig.uart.rx_frame(10 * MS, byte, BIT_2400)
        rig.sched.run_until(40 * MS)
        assert all("FE" in e for _, _, e in rig.rx if "BI" in e)
        got = " ".join(f"{b:02X}" + ("/BI" if "BI" in e else "/FE" if "FE" in e else "")
                       for _, b, e in rig.rx)
        assert got == want, hex(byte)


# ---- LSR rules ------------------------------------------------------------------------------------
def test_framing_error_shows_at_fifo_head_and_clears_on_lsr_read():
    rig = Rig()
    rig.listing_init()
    u = rig.uart
    t0 = 10 * MS + 5000
    u.rx_frame(t0, ord("A"), BIT_2400)
    u.rx_frame(t0 + 20 * BIT_2400, 0x55, BIT_2400, parity="S")   # 0 where the stop bit belongs
    u.rx_frame(t0 + 60 * BIT_2400, ord("B"), BIT_2400)
    rig.sched.run_until(t0 + 80 * BIT_2400)
    # the receiver re-synchronised on the bad stop bit and clocked in an all-mark 0xFF
    assert [(b, set(e)) for _, b, e in rig.rx] == [(0x41, set()), (0x55, {"FE"}), (0xFF, set()),
                                                   (0x42, set())]
    assert rig.lsr() == 0xE1            # DR + THRE + TEMT + RXFE: an error is in the FIFO
    assert rig.lsr() == 0xE1            # RXFE stays: the error char is behind the head
    assert u.read(0) == 0x41
    assert u.peek(5) == 0xE9            # FE now belongs to the head
    assert rig.lsr() == 0xE9
    assert rig.lsr() == 0x61            # FE and RXFE cleared by the read
    assert [u.read(0) for _ in range(3)] == [0x55, 0xFF, 0x42]
    assert rig.lsr() == LSR_IDLE
    assert rig.whats() == ["framing-error"]


def test_overrun_17th_byte_into_full_fifo_is_lost():
    rig = Rig()
    rig.listing_init()
    data = bytes(range(0x30, 0x41))                      # 17 bytes
    t0 = 10 * MS
    rig.send(data, t0=t0)
    stop17 = stop_sample(t0 + 16 * 10 * BIT_2400)
    rig.sched.run_until(stop17 - 1)
    assert rig.uart.peek(5) == 0x61                      # full, no overrun yet
    rig.sched.run_until(stop17)
    assert rig.uart.peek(5) == 0x63                      # OE at once
    assert rig.rx[-1][1:] == (0x40, frozenset({"OE"}))
    assert rig.lsr() == 0x63 and rig.lsr() == 0x61       # OE cleared by the LSR read
    assert bytes(rig.uart.read(0) for _ in range(16)) == data[:16]
    assert rig.lsr() == LSR_IDLE
    assert rig.uart.read(0) == 0x3F                      # empty: the policy answer, last value
    assert rig.whats() == ["overrun", "rbr-read-empty"]


def test_16450_variant_overwrites_rbr_on_overrun():
    rig = Rig(fifo_depth=1)
    rig.listing_init()
    assert rig.whats() == ["fcr-unsupported"] and rig.uart.read(2) == 0x01
    rig.send(b"XY", t0=10 * MS)
    rig.sched.run_until(20 * MS)
    assert rig.lsr() == 0x63 and rig.uart.read(0) == ord("Y")
    assert rig.lsr() == LSR_IDLE


def test_fifo_off_after_init_is_a_16450_with_one_byte_rbr():
    rig = Rig()
    rig.listing_init()
    rig.uart.write(2, 0x00)
    assert rig.uart.read(2) == 0x01
    rig.send(b"XY", t0=10 * MS)
    rig.sched.run_until(20 * MS)
    assert rig.lsr() == 0x63 and rig.uart.read(0) == ord("Y")


def test_parity_even_odd_mark_space():
    cases = [(0x1A, dict(data_bits=7, parity="E"), set()), (0x1A, dict(data_bits=7, parity="O"), {"PE"}),
             (0x0B, dict(parity="O"), set()), (0x0B, dict(parity="E"), {"PE"}),
             (0x2B, dict(parity="M"), set()), (0x2B, dict(parity="S"), {"PE"}),
             (0x3B, dict(parity="S"), set()), (0x3B, dict(parity="M"), {"PE"})]
    for lcr, fmt, errors in cases:
        rig = Rig()
        rig.listing_init()
        rig.uart.write(3, lcr)
        rig.uart.rx_frame(10 * MS, 0x53, BIT_2400, **fmt)
        rig.sched.run_until(30 * MS)
        assert [(b, set(e)) for _, b, e in rig.rx] == [(0x53, errors)], (lcr, fmt)
        assert rig.lsr() == 0x61 | (0x84 if errors else 0)
        assert rig.lsr() == 0x61
        assert rig.whats() == (["parity-error"] if errors else [])


def test_break_loads_one_zero_with_bi_then_waits_for_mark():
    rig = Rig()
    rig.listing_init()
    t0 = 10 * MS
    rig.uart.line_break(t0, 30 * BIT_2400)               # three word times at space
    rig.uart.rx_frame(t0 + 32 * BIT_2400, ord("K"), BIT_2400)
    rig.sched.run_until(t0 + 50 * BIT_2400)
    assert [(b, set(e)) for _, b, e in rig.rx] == [(0x00, {"BI", "FE"}), (ord("K"), set())]
    assert rig.lsr() == 0x61 | 0x18 | 0x80               # DR THRE TEMT, FE BI, RXFE
    assert rig.lsr() == 0x61
    assert [rig.uart.read(0), rig.uart.read(0)] == [0x00, ord("K")]
    assert rig.whats() == ["break"]


def test_late_frame_is_reported():
    rig = Rig()
    rig.listing_init()
    rig.uart.rx_frame(10 * MS, 0x41, BIT_2400)
    rig.uart.rx_frame(12 * MS, 0x42, BIT_2400)           # overlaps what was already decided
    assert rig.whats() == ["rx-late"]


def test_slow_receiver_decides_beyond_the_last_frame_after_the_line_latency():
    for latency in (2 * MS, 0):
        rig = Rig(line_latency_ns=latency)
        rig.listing_init(dll=0x60)                       # 1200 baud receiving 2400
        t0 = 10 * MS + 5000
        rig.uart.rx_frame(t0, 0xFE, BIT_2400)            # start + d0: one 1200-baud bit of space
        stop = stop_sample(t0, dll=0x60)                 # 9.5 bits at 1200: past the frame's end
        assert stop > t0 + 10 * BIT_2400
        rig.sched.run_until(stop + latency - 1)
        assert rig.uart.peek(5) & 1 == 0
        rig.sched.run_until(stop + latency)
        assert rig.uart.peek(5) & 1 == 1 and rig.uart.read(0) == 0xFF


def test_waveform_memory_stays_bounded():
    rig = Rig()
    rig.listing_init()
    rig.send(bytes(range(256)) * 4, t0=MS)
    acquire_sonar_data(rig, until_ns=6_000 * MS, period_ns=2 * MS)
    assert rig.uart.snapshot()["line_intervals"] <= 2
    assert len(rig.rx) == 1024 and rig.whats() == []


# ---- FCR, IIR, IER, MSR -------------------------------------------------------------------------------
@pytest.mark.parametrize("fcr, trigger", [(0x07, 1), (0x47, 4), (0x87, 8), (0xC7, 14)])
def test_rx_trigger_levels(fcr, trigger):
    rig = Rig()
    rig.listing_init()
    rig.uart.write(2, fcr)
    rig.uart.write(1, 0x01)                              # ERBFI
    rig.send(bytes(range(20)), t0=10 * MS)
    stop = [stop_sample(10 * MS + k * 10 * BIT_2400) for k in range(20)]
    rig.sched.run_until(stop[trigger - 1] - 1)
    assert rig.uart.peek(2) == 0xC1
    rig.sched.run_until(stop[trigger - 1])
    assert rig.uart.peek(2) == 0xC4
    assert rig.irq[-1] == (stop[trigger - 1], True)


def test_fcr_clears_and_ignored_bits():
    rig = Rig()
    rig.listing_init()
    rig.send(b"abc", t0=10 * MS)
    rig.sched.run_until(30 * MS)
    rig.uart.write(2, 0xC3)                              # clear RX FIFO
    assert rig.lsr() == LSR_IDLE
    rig.uart.write(2, 0xC6)                              # bit 0 clear: FIFOs off, the rest ignored
    assert rig.uart.read(2) == 0x01 and rig.whats() == ["fcr-bits-ignored"]


def test_iir_priorities_and_clearing():
    rig = Rig()
    rig.listing_init()
    u = rig.uart
    u.write(3, 0x1B)                                     # 8E1
    u.write(2, 0x07)                                     # trigger 1
    u.write(1, 0x0F)                                     # all four sources
    assert u.read(2) == 0xC2                             # THR empty at once when ETBEI is set
    assert u.read(2) == 0xC1                             # ... cleared by reading IIR
    u.rx_frame(10 * MS, 0x01, BIT_2400, parity="O")      # parity error
    rig.sched.run_until(20 * MS)
    assert u.read(2) == 0xC6                             # line status first
    assert u.read(5) & 0x04
    assert u.read(2) == 0xC4                             # then received data
    assert u.read(0) == 0x01 and u.read(2) == 0xC1
    u.set_modem_inputs(cts=True)
    assert u.read(2) == 0xC0 and u.read(6) == 0x11
    assert u.read(2) == 0xC1 and u.read(6) == 0x10


def test_character_timeout_after_four_char_times():
    rig = Rig()
    rig.listing_init()
    rig.uart.write(1, 0x01)
    rig.uart.rx_frame(10 * MS, 0x31, BIT_2400)
    stop = stop_sample(10 * MS)
    timeout = stop + 4 * 4_166_667                      # 4 char times of 10 bits
    rig.sched.run_until(timeout - 1)
    assert rig.uart.peek(2) == 0xC1
    rig.sched.run_until(timeout)
    assert rig.uart.peek(2) == 0xCC
    assert rig.uart.read(0) == 0x31 and rig.uart.read(2) == 0xC1


def test_modem_status_deltas_and_teri():
    rig = Rig()
    u = rig.uart
    u.set_modem_inputs(ri=True, dcd=True)
    assert u.read(6) == 0xC8                             # RI DCD, ΔDCD (no TERI on the leading edge)
    u.set_modem_inputs(ri=False)
    assert u.read(6) == 0x84 and u.read(6) == 0x80       # TERI on RI's trailing edge, then cleared


# ---- transmitter and loopback ---------------------------------------------------------------------------
def test_thre_and_temt_timing_after_thr_writes():
    rig = Rig()
    rig.listing_init()
    u = rig.uart
    char_ns = 4_166_667                                  # 10 bits at 2400, rounded up to 1 ns
    t0 = 2 * MS
    rig.sched.run_until(t0)
    u.write(0, 0x41)
    assert u.peek(5) == 0x20                             # in the TSR: THRE, not TEMT
    u.write(0, 0x42)
    assert u.peek(5) == 0x00                             # waiting in the FIFO
    rig.sched.run_until(t0 + char_ns - 1)
    assert u.peek(5) == 0x00
    rig.sched.run_until(t0 + char_ns)
    assert u.peek(5) == 0x20
    rig.sched.run_until(t0 + 2 * char_ns - 1)
    assert u.peek(5) == 0x20
    rig.sched.run_until(t0 + 2 * char_ns)
    assert u.peek(5) == LSR_IDLE
    assert rig.tx == [(t0, 0x41), (t0 + char_ns, 0x42)]


def test_thre_interrupt_only_after_the_tx_fifo_drains():
    rig = Rig()
    rig.listing_init()
    u = rig.uart
    u.write(1, 0x02)                                     # ETBEI
    assert u.read(2) == 0xC2 and u.read(2) == 0xC1
    char_ns = 4_166_667
    t0 = MS
    rig.sched.run_until(t0)
    for b in b"abc":
        u.write(0, b)
    assert u.peek(2) == 0xC1                             # two bytes still queued
    rig.sched.run_until(t0 + 2 * char_ns - 1)
    assert u.peek(2) == 0xC1
    rig.sched.run_until(t0 + 2 * char_ns)                # 'c' enters the TSR: FIFO empty
    assert u.peek(2) == 0xC2 and u.peek(5) == 0x20       # THRE while the TSR still shifts
    assert rig.irq[-1] == (t0 + 2 * char_ns, True)
    u.write(0, ord("d"))                                 # a THR write clears it
    assert u.peek(2) == 0xC1 and rig.irq[-1] == (t0 + 2 * char_ns, False)


def test_thr_overflow_policy():
    rig = Rig()
    rig.listing_init()
    for b in range(18):                                  # 1 in the TSR + 16 in the FIFO + 1 more
        rig.uart.write(0, b)
    assert rig.whats() == ["thr-overflow"]
    rig.sched.run_until(200 * MS)
    assert [b for _, b in rig.tx] == list(range(16)) + [17]


def test_loopback_returns_tx_bytes_and_mirrors_mcr_in_msr():
    rig = Rig()
    rig.listing_init()
    u = rig.uart
    u.write(4, 0x1B)                                     # LOOP + OUT2 + RTS + DTR
    assert u.read(6) & 0xF0 == 0xB0                      # DCD DSR CTS from OUT2 DTR RTS
    rig.sched.run_until(MS)
    u.write(0, 0x5A)
    u.rx_frame(MS, 0x11, BIT_2400)                       # SIN is disconnected in loopback
    rig.sched.run_until(20 * MS)
    assert rig.tx == []                                  # SOUT held at mark
    assert [b for _, b, _ in rig.rx] == [0x5A] and u.read(0) == 0x5A
    assert rig.lsr() == LSR_IDLE


# ---- policies and configuration ----------------------------------------------------------------------
def test_divisor_zero_stops_the_chip_until_programmed():
    rig = Rig()
    u = rig.uart
    u.write(3, 0x03)
    u.rx_frame(MS, 0x41, BIT_2400)
    u.write(0, 0x61)
    rig.sched.run_until(50 * MS)
    assert rig.rx == [] and rig.tx == [] and u.baud == 0.0
    assert rig.whats() == ["divisor-zero", "divisor-zero"]
    u.write(3, 0x83)
    u.write(0, 0x30)
    u.write(3, 0x03)
    assert rig.tx == [(50 * MS, 0x61)]


def test_rbr_empty_policy_zero():
    rig = Rig(rbr_empty="zero")
    rig.listing_init()
    rig.uart.rx_frame(MS, 0x41, BIT_2400)
    rig.sched.run_until(20 * MS)
    assert rig.uart.read(0) == 0x41 and rig.uart.read(0) == 0x00
    assert rig.whats() == ["rbr-read-empty"]


def test_peek_and_snapshot_have_no_side_effects():
    rig = Rig()
    rig.listing_init()
    rig.uart.write(1, 0x07)
    rig.uart.line_break(MS, 20 * BIT_2400)
    rig.sched.run_until(20 * MS)
    before = rig.uart.snapshot()
    assert [rig.uart.peek(o) for o in range(8)] == [rig.uart.peek(o) for o in range(8)]
    assert rig.uart.snapshot() == before
    assert rig.uart.read(2) == 0xC6 and rig.lsr() == 0xF9
    assert rig.whats() == ["break"]


def test_configuration_mistakes_raise():
    sched = Scheduler()
    with pytest.raises(ValueError):
        Uart16550(sched, fifo_depth=0)
    with pytest.raises(ValueError):
        Uart16550(sched, rbr_empty="garbage")
    u = Uart16550(sched)
    with pytest.raises(ValueError):
        u.rx_frame(0, 0x41, BIT_2400, data_bits=9)
    with pytest.raises(ValueError):
        u.line_break(0, 0)


# ---- a long generated stream against the reference model's recorded outputs ----------------------
def _stream_digest(seed: int, steps: int = 2500, **kw) -> str:
    """Random register reads/writes/peeks, frames at several bauds and formats (delivered up to
    3 ms late), breaks, modem pins and resets; every read value, IRQ edge, received and sent
    byte, snapshot and event, hashed."""
    import hashlib
    import json
    import random
    rng = random.Random(seed)
    sched = Scheduler()
    events = EventSink(sched, "controller")
    out = []
    u = Uart16550(sched, events, on_intr=lambda t, v: out.append(("irq", t, v)),
                  on_rx_char=lambda t, b, e: out.append(("rx", t, b, sorted(e))),
                  on_tx=lambda t, b: out.append(("tx", t, b)), **kw)
    line_t = 0
    for _ in range(steps):
        sched.run_until(sched.now + rng.choice((0, 1_000, 50_000, 400_000, 2_000_000)))
        op = rng.random()
        if op < 0.30:
            bit = rng.choice((416_667, 416_667, 208_333, 833_333, 104_167))
            fmt = rng.choice(((8, "N", 1), (8, "N", 1), (7, "E", 1), (8, "O", 2), (5, "M", 1.5),
                              (6, "S", 1)))
            t0 = max(line_t, sched.now - rng.choice((0, 500_000, 1_500_000, 3_000_000)))
            u.rx_frame(t0, rng.randrange(256), bit, *fmt)
            line_t = t0 + 12 * bit
        elif op < 0.32:
            t0 = max(line_t, sched.now - 1_000_000)
            dur = rng.choice((1_000_000, 6_000_000, 30_000))
            u.line_break(t0, dur)
            line_t = t0 + dur
        elif op < 0.62:
            off = rng.choice((5, 5, 0, 0, 2, 6, 1, 3, 4, 7))
            out.append(("r", off, u.read(off), sched.now))
        elif op < 0.66:
            off = rng.randrange(8)
            out.append(("p", off, u.peek(off)))
        elif op < 0.955:
            off = rng.choice((0, 0, 1, 2, 3, 3, 4, 5, 6, 7))
            val = {3: rng.choice((0x03, 0x03, 0x83, 0x80, 0x1A, 0x0B, 0x2B, 0x3B, 0x04, 0x07, 0x43)),
                   2: rng.choice((0xC7, 0x07, 0x01, 0x41, 0x81, 0x00, 0x0E, 0x09)),
                   1: rng.choice((0x00, 0x0F, 0x01, 0x02, 0x04, 0x08, 0x05)),
                   4: rng.choice((0x0B, 0x1B, 0x03, 0x00, 0x1F, 0x10))}.get(off, rng.randrange(256))
            if off == 0 and u.snapshot()["regs"]["LCR"] & 0x80:
                val = rng.choice((0x30, 0x18, 0x0C, 0x60, 0x00))
            if off == 1 and u.snapshot()["regs"]["LCR"] & 0x80:
                val = rng.choice((0x00, 0x00, 0x01))
            u.write(off, val)
            out.append(("w", off, val, sched.now))
        elif op < 0.995:
            u.set_modem_inputs(**{rng.choice(("cts", "dsr", "ri", "dcd")): rng.random() < 0.5})
        else:
            u.reset()
        if rng.random() < 0.05:
            out.append(("snap", sorted(u.snapshot().items(), key=str)))
    sched.run_until(sched.now + 50_000_000)
    out.append(("snap", sorted(u.snapshot().items(), key=str)))
    out.append(("events", events.events))
    return hashlib.sha256(json.dumps(out, sort_keys=True).encode()).hexdigest()[:16]


# Recorded from the IntFlag model at af068d3, before the plain-int hot paths: same LSR/IIR/MSR
# values, same bytes and times, same events, for the 16550, the 16450 and the other policies.
@pytest.mark.parametrize("seed, kw, expected", [
    (1, {}, "aad834e308189245"),
    (2, {}, "91ae0412fca64830"),
    (3, dict(fifo_depth=1), "344a3a8442ef919c"),
    (4, dict(rbr_empty="zero", divisor_zero="65536", thr_full="drop"), "9c476aea700f45ad"),
])
def test_generated_stream_gives_the_reference_models_outputs(seed, kw, expected):
    assert _stream_digest(seed, **kw) == expected
