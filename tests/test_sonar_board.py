"""Sonar board: the App. 3 firmware's timing, packet bytes, UART frames, stall, read-glitch policy."""
import copy

from emulators import platform as platform_file
from emulators.boards.sonar import (BINH_TICKS, HOLD_TICKS, FirmwareTiming, SonarBoard,
                                    distance_in, format_packet)
from wire.events import EventSink
from wire.sched import MS, S, Scheduler

TIMING = FirmwareTiming()
FIRST_INIT_CYCLE = TIMING.startup_cycles + TIMING.setup_cycles + 4608 + TIMING.group_entry_cycles
TIMER_LAG = TIMING.init_to_timer0_cycles
BIT_CYCLES = 384                                  # TH1 = 0xF4, SMOD = 0: 2400 baud


def cycle_ns(c):                                  # independent of the board: 12 / 11.0592 MHz
    return -(-c * 78125 // 72)


def ns_cycle(t):
    return t * 72 // 78125


def default_delays(transducer):
    return [(10 + transducer) * MS]


class Rig:
    def __init__(self, delays=default_delays, platform=None, **kw):
        self.sched = Scheduler()
        self.events = EventSink(self.sched)
        self.frames, self.pings, self.pin_log = [], [], []
        self.delays = delays
        self.started = False
        self.board = SonarBoard(self.sched, self.events, self.ping, self.tx, platform,
                                on_pin=lambda net, lv: self.pin_log.append((self.sched.now, net, lv)),
                                **kw)

    def ping(self, transducers):
        self.pings.append((self.sched.now, list(transducers)))
        return [list(self.delays(t)) for t in transducers]

    def tx(self, t_ns, byte, bit_ns):
        assert t_ns == self.sched.now
        self.frames.append((t_ns, byte, bit_ns))

    def run(self, t_ns):
        if not self.started:
            self.board.start()
            self.started = True
        self.sched.run_until(t_ns)
        return self

    def edges(self, net):
        return [(t, lv) for t, n, lv in self.pin_log if n == net]


def expected_ticks(init_ns, delay_ns):
    return ns_cycle(init_ns + delay_ns) - ns_cycle(init_ns) - TIMER_LAG


def test_first_init_after_the_5ms_setup_wait():
    rig = Rig().run(10 * MS)
    assert rig.pings[0] == (cycle_ns(FIRST_INIT_CYCLE), [0, 3, 6])
    start = TIMING.startup_cycles + TIMING.setup_cycles
    assert cycle_ns(start + 4608) - cycle_ns(start) == 5_000_000      # 4608 ticks = 5 ms exactly
    assert not [e for e in rig.events.events if e["what"] == "init-during-power-up"]


def test_packet_bytes_for_echoes_at_known_delays():
    rig = Rig().run(1 * S)
    inits = {tuple(trs): t for t, trs in rig.pings[:3]}
    distances = [0] * 9
    for trs, t_init in inits.items():
        for m, tr in enumerate(trs):
            group = rig.pings.index((t_init, list(trs)))
            distances[3 * m + group] = distance_in(expected_ticks(t_init, default_delays(tr)[0]))
    packet = bytes(b for _, b, _ in rig.frames[:29])
    assert packet == format_packet(distances)
    assert packet == b"S066073079086093099106113119E"
    assert len(packet) == 29 and rig.board.stats()["last_packet"] == packet.decode()


def test_firing_groups_close_their_gates():
    rig = Rig()
    rig.board.start()
    rig.sched.run_until(cycle_ns(FIRST_INIT_CYCLE) + 150 * MS)    # inside group 2
    pins = rig.board.pins
    closed = {n for n in ("SENSOR_0", "SENSOR_45", "SENSOR_90", "SENSOR_135", "SENSOR_180",
                          "SENSOR_225", "SENSOR_270", "SENSOR_315", "SENSOR_360") if pins[n]}
    assert closed == {"SENSOR_45", "SENSOR_180", "SENSOR_315"}
    rig.sched.run_until(1 * S)
    assert [trs for _, trs in rig.pings[:3]] == [[0, 3, 6], [1, 4, 7], [2, 5, 8]]


def test_binh_rises_at_830_ticks():
    rig = Rig()
    rig.board.start()
    t_binh = cycle_ns(FIRST_INIT_CYCLE + TIMER_LAG + BINH_TICKS)
    rig.sched.run_until(t_binh - 1)
    assert [rig.board.pins[f"BINH{m}"] for m in (1, 2, 3)] == [0, 0, 0]
    assert rig.board.pins["INIT1"] == 1
    rig.sched.run_until(t_binh)
    assert [rig.board.pins[f"BINH{m}"] for m in (1, 2, 3)] == [1, 1, 1]
    assert abs((t_binh - cycle_ns(FIRST_INIT_CYCLE)) - 906_000) < 1_000       # ~0.9 ms


def test_echo_and_init_edges():
    rig = Rig()
    rig.board.start()
    t_init = cycle_ns(FIRST_INIT_CYCLE)
    rig.sched.run_until(t_init + 10 * MS - 1)
    assert rig.board.pins["ECHO1"] == 0
    rig.sched.run_until(t_init + 10 * MS)
    assert rig.board.pins["ECHO1"] == 1
    low = FIRST_INIT_CYCLE + TIMER_LAG + HOLD_TICKS + TIMING.timer0_restart_cycles + HOLD_TICKS \
        + TIMING.init_low_cycles
    rig.sched.run_until(cycle_ns(low) - 1)
    assert rig.board.pins["INIT1"] == 1 and rig.board.pins["ECHO1"] == 1
    rig.sched.run_until(cycle_ns(low))
    assert rig.board.pins["INIT1"] == rig.board.pins["ECHO1"] == rig.board.pins["BINH1"] == 0
    assert rig.edges("INIT1") == [(t_init, 1), (cycle_ns(low), 0)]
    assert rig.edges("ECHO1") == [(t_init + 10 * MS, 1), (cycle_ns(low), 0)]


def test_late_echo_skips_the_first_hold():
    late = 55 * MS                                # past the 46080-tick (50 ms) mark
    rig = Rig(delays=lambda tr: [late] if tr == 3 else [5 * MS])
    rig.board.start()
    t_init = cycle_ns(FIRST_INIT_CYCLE)
    rig.sched.run_until(1 * S)
    ticks = expected_ticks(t_init, late)
    assert ticks > HOLD_TICKS
    low = ns_cycle(t_init + late) + TIMING.timer0_restart_cycles + HOLD_TICKS + TIMING.init_low_cycles
    assert rig.edges("INIT2")[1] == (cycle_ns(low), 0)
    assert rig.board.stats()["last_ticks"][3] == ticks
    assert rig.board.stats()["last_distances"][3] == distance_in(ticks)


def test_bytes_are_back_to_back_10_bit_frames_at_2400_baud():
    rig = Rig().run(1 * S)
    starts = [t for t, _, _ in rig.frames[:29]]
    assert {bit for _, _, bit in rig.frames} == {416_667}
    gaps = [b - a for a, b in zip(starts, starts[1:])]
    assert set(gaps) <= {4_166_666, 4_166_667}
    c0 = ns_cycle(starts[0])
    assert all(starts[k] == cycle_ns(c0 + k * 10 * BIT_CYCLES) for k in range(29))
    assert starts[28] - starts[0] in (116_666_666, 116_666_667)  # 28 frames, no drift


def test_first_byte_waits_for_the_baud_grid():
    rig = Rig().run(1 * S)
    low3 = ns_cycle(rig.edges("INIT1")[5][0])     # INIT low after group 3
    write = low3 + TIMING.compute_cycles
    origin = TIMING.startup_cycles + 256 - 12     # timer 1: TL1 from 0, reload 0xF4
    start = origin + ((write - origin) // BIT_CYCLES + 1) * BIT_CYCLES + 1
    assert rig.frames[0][0] == cycle_ns(start)


def test_packet_period_is_about_0_43_s():
    rig = Rig().run(3 * S)
    s_times = [t for i, (t, b, _) in enumerate(rig.frames) if i % 29 == 0]
    assert all(b == ord("S") for i, (_, b, _) in enumerate(rig.frames) if i % 29 == 0)
    periods = [b - a for a, b in zip(s_times, s_times[1:])]
    assert len(periods) >= 5
    for p in periods:
        assert 0.42 * S < p < 0.44 * S
        assert ns_cycle(p + 1) in (395_136, 395_137)             # 1029 bit times, locked to the grid
    assert rig.board.stats()["packets_sent"] == len(rig.frames) // 29


def test_distance_formula_truncates_at_edges():
    assert distance_in(0) == 0
    assert distance_in(138) == 0 and distance_in(139) == 1       # 139 * 13.02 / 1800 = 1.0054
    assert distance_in(29_999) == 216 and distance_in(30_000) == 217   # exactly 217.0
    assert distance_in(59_999) == 433 and distance_in(60_000) == 434
    assert distance_in(65_535) == 474


def test_a_module_that_never_echoes_stalls_the_board():
    rig = Rig(delays=lambda tr: [] if tr == 4 else [5 * MS])
    rig.run(5 * S)
    stats = rig.board.stats()
    assert stats["stalled"] is True and stats["packets_sent"] == 0 and rig.frames == []
    assert stats["groups_fired"] == 2
    stalls = [e for e in rig.events.events if e["what"] == "echo-wait-stalled"]
    assert len(stalls) == 1 and stalls[0]["transducers"] == [4] and stalls[0]["wire"] == "sonar-firmware"
    assert rig.board.pins["INIT2"] == 1                          # INIT held high for ever


def test_no_stall_when_all_echo():
    rig = Rig().run(2 * S)
    assert rig.board.stats()["stalled"] is False
    assert not [e for e in rig.events.events if e["kind"] == "protocol"]


def glitch_delay(rig, true_ticks):
    """Echo delay that makes timer 0 read `true_ticks` at the echo for every transducer."""
    def delays(_tr):
        c_init = rig.board.ns_cycle(rig.sched.now)
        return [rig.board.cycle_ns(c_init + TIMER_LAG + true_ticks) - rig.sched.now]
    return delays


def test_timer_read_glitch_is_off_by_default():
    rig = Rig()
    rig.delays = glitch_delay(rig, 0x1001)
    rig.run(1 * S)
    assert rig.board.stats()["last_ticks"] == [0x1001] * 9
    assert rig.board.stats()["timer_glitches"] == 0


def test_timer_read_glitch_policy_reads_256_low_across_a_tl0_wrap():
    rig = Rig(timer_read_glitch=True)
    rig.delays = glitch_delay(rig, 0x1001)        # TH0 read 3 cycles earlier still says 0x0F
    rig.run(1 * S)
    assert rig.board.stats()["last_ticks"] == [0x0F01] * 9
    glitches = [e for e in rig.events.events if e["what"] == "timer0-read-glitch"]
    assert len(glitches) >= 9 and rig.board.stats()["timer_glitches"] == len(glitches)
    assert all(g["timer0"] == 0x1001 and g["read"] == 0x0F01 for g in glitches)
    rig2 = Rig(timer_read_glitch=True)
    rig2.delays = glitch_delay(rig2, 0x1003)      # low byte past the read gap: no glitch
    rig2.run(1 * S)
    assert rig2.board.stats()["last_ticks"] == [0x1003] * 9


def test_packet_slots_follow_module_and_group_from_the_platform():
    platform = copy.deepcopy(platform_file.load())
    trs = platform["sonar"]["transducers"]
    trs[0]["module"], trs[3]["module"] = 2, 1     # swap SENSOR_0 and SENSOR_135 between modules
    rig = Rig(platform=platform).run(1 * S)
    assert rig.pings[0][1] == [3, 0, 6]
    distances = rig.board.stats()["last_distances"]
    # slot 0 = module 1, group 1 = now transducer 3 (13 ms); slot 3 = transducer 0 (10 ms)
    assert distances[0] == distance_in(expected_ticks(rig.pings[0][0], 13 * MS))
    assert distances[3] == distance_in(expected_ticks(rig.pings[0][0], 10 * MS))


def test_same_inputs_same_bytes_from_any_start_time():
    a = Rig().run(2 * S)
    b = Rig()
    b.sched.run_until(7 * S + 123)
    b.board.start()
    b.sched.run_until(9 * S + 123)
    assert [x[1] for x in a.frames] == [x[1] for x in b.frames]
    assert [x[0] - a.frames[0][0] for x in a.frames] == [x[0] - b.frames[0][0] for x in b.frames]


def test_restart_mid_packet_drops_the_frames_in_flight():
    rig = Rig().run(1 * S)
    t_s = rig.frames[0][0]
    rig2 = Rig()
    rig2.board.start()
    rig2.sched.run_until(t_s + 10 * MS)           # 'S' and a few digits are out
    sent = len(rig2.frames)
    rig2.board.start()                            # power-on reset in the middle of the packet
    rig2.sched.run_until(t_s + 10 * MS + 440 * MS)
    assert sent == 3
    restarted = rig2.frames[sent:]
    assert restarted and restarted[0][1] == ord("S") and bytes(f[1] for f in restarted[:29]).endswith(b"E")
    assert abs(restarted[0][0] - (t_s + 10 * MS) - t_s) <= 1     # as after the first power-on
    snap = rig2.board.snapshot()
    assert snap["sfr"]["SCON"] & 0x10 and snap["sfr"]["TH1"] == 0xF4 and snap["state"] in (
        "group-entry", "blanking", "echo-wait", "hold")


def test_distance_in_is_single_precision_arithmetic_for_every_echo_count():
    """The float32 arithmetic of the listing's distance, checked against numpy's float32 for
    every 16-bit timer count and beyond (the board computes it without numpy)."""
    import numpy as np
    mul, div = np.float32(13.02), np.float32(1800)
    for ticks in [*range(0, 1 << 16), *range(1 << 16, 1 << 24, 997), (1 << 24) - 1]:
        assert distance_in(ticks) == int(np.float32(ticks) * mul / div), ticks
