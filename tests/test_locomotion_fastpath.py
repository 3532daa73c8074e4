"""The locomotion board's fast path against its reference path, on recorded and generated streams.

`LocomotionBoard(fast_path=True)` (the default) wires each PPI port straight to its nets with the
port levels decoded once; `fast_path=False` sends every port change through `_output`, the
reference that also serves the pin log and stuck nets. Driven by the same stream, the two must
give the same reads, the same PWM/SIGN after every quantum, the same events (bus-contention once
per Read_Register among them), stats, and chip and PPI state.
"""
import random
from functools import partial

import pytest

import locomotion_stream as S
from emulators.boards.locomotion import LocomotionBoard

SECOND = 1_000_000_000


@pytest.fixture(autouse=True)
def python_host(monkeypatch):
    """These are the Python host's paths (tests/test_locomotion_compiled.py holds the compiled
    board to them)."""
    monkeypatch.setenv("LOCO_CORE", "python")


def both(log, faults=(), **kw):
    fast, ref = S.Rig(faults, fast_path=True, **kw), S.Rig(faults, fast_path=False, **kw)
    return S.replay(log, fast), S.replay(log, ref)


@pytest.mark.parametrize("policy", ["tolerant", "strict"])
def test_recorded_map_stream_gives_the_same_outputs(map_stream, policy):
    fast, ref = both(map_stream, policy=policy)
    assert sum(rec[0] == "w" for rec in map_stream) > 16000
    assert fast["dones"] == ref["dones"] and any(d["left"][0] for d in fast["dones"])
    assert fast == ref


def test_recorded_reads_give_the_same_values_and_contention_events(fuzzy_stream):
    fast, ref = both(fuzzy_stream)
    contentions = [e for e in fast["events"] if e["what"] == "bus-contention"]
    assert len(fast["reads"]) > 100 and len(contentions) == len(fast["reads"])
    assert fast == ref


def test_stuck_nets_take_the_reference_path_and_back(map_stream):
    faults = [(2_500_000_000, 3_000_000_000, "ppi1", "A", 1, 1),    # left ALE cut
              (3_000_000_000, 3_500_000_000, "ppi1", "C", 2, 0),    # left AD2 shorted low
              (3_200_000_000, 3_400_000_000, "ppi1", "A", 6, 0)]    # right CS shorted low
    fast, ref = both(map_stream, faults)
    whats = {e["what"] for e in fast["events"]}
    assert "rw-change-cs-low" in whats and fast["line_faults"]
    assert fast == ref


def test_the_fast_path_is_what_runs(map_stream, monkeypatch):
    calls = []
    reference = LocomotionBoard._output
    monkeypatch.setattr(LocomotionBoard, "_output",
                        lambda self, *a: (calls.append(a), reference(self, *a))[1])
    S.replay(map_stream, S.Rig())
    assert calls == []
    S.replay(map_stream[:2000], S.Rig(fast_path=False))
    assert calls


def generated_stream(seed: int, quanta: int = 400) -> list[tuple]:
    """The listing's bus routines with random registers and values, mixed with random port and
    control writes (input directions, bit set/reset, mirrors, undecoded addresses) and reads,
    over quanta of random wheel counts."""
    rng = random.Random(seed)
    log, t, counts = [], 0, [0, 0]
    for q in range(quanta):
        t0 = q * 5_000_000
        payload, counts = S.wheel_counts(rng, counts, 40)
        log.append(("b", t0, payload))
        t = t0 + rng.randint(0, 200_000)
        for _ in range(rng.randint(0, 6)):
            for cycle in rng.choice([listing_write, listing_read, noise])(rng):
                t += rng.randint(1_000, 60_000)
                if t >= t0 + 5_000_000:
                    break
                log.append(cycle[:-1] + (t,) if cycle[0] == "r" else cycle[:3] + (t,))
        log += [("e", t0 + 5_000_000), ("d",)]
    return log


def listing_write(rng):
    reg = rng.choice([0x00, 0x05, 0x07, 0x08, 0x09, 0x0C, 0x0D, 0x0E, 0x0F, 0x13, 0x17, 0x20,
                      0x22, 0x23, 0x24, 0x26, 0x27, 0x28, 0x29, 0x3C, rng.randrange(64)])
    value = rng.choice([0x00, 0x01, 0x02, 0x03, 0x08, 0x0B, 0x0D, 0xFF, rng.randrange(256)])
    return write_cycles(rng.random() < 0.5, reg, value)


def write_cycles(left: bool, reg: int, value: int) -> list[tuple]:
    """The listing's Write_To_Register: 7 port writes (time 0: the caller places them)."""
    ad, ale, cs, up = (0x302, 0xFD, 0xFA, 0xFE) if left else (0x301, 0xDF, 0xAF, 0xEF)
    return [("w", 0x303, 0x80, 0), ("w", ad, reg, 0), ("w", 0x300, ale, 0), ("w", 0x300, cs, 0),
            ("w", ad, value, 0), ("w", 0x300, up, 0), ("w", 0x300, 0xFF, 0)]


def listing_read(rng):
    reg = rng.choice([0x00, 0x07, 0x0C, 0x12, 0x13, 0x14, 0x34, 0x35, rng.randrange(64)])
    left = rng.random() < 0.5
    ad, ale, cs, oe, mode = (0x302, 0xFD, 0xFB, 0xF7, 0x89) if left else (0x301, 0xDF, 0xBF, 0x7F,
                                                                          0x82)
    return [("w", 0x303, 0x80, 0), ("w", ad, reg, 0), ("w", 0x300, ale, 0), ("w", 0x300, cs, 0),
            ("w", 0x300, 0xFF, 0), ("w", 0x300, oe, 0), ("w", 0x303, mode, 0), ("r", ad, 0),
            ("w", 0x300, 0xFF, 0)]


def noise(rng):
    out = []
    for _ in range(rng.randint(1, 4)):
        address = rng.choice([0x300, 0x301, 0x302, 0x303, 0x304, 0x307, 0x308, 0x30A, 0x30B,
                              0x30E, 0x2FF, 0x318])
        if rng.random() < 0.3:
            out.append(("r", address, 0))
        elif address & 3 == 3:
            out.append(("w", address, rng.choice([0x80, 0x89, 0x82, 0x9B, 0x90, 0x81, 0x88,
                                                  rng.randrange(256)]), 0))
        else:
            out.append(("w", address, rng.randrange(256), 0))
    return out


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("policy", ["tolerant", "strict"])
def test_generated_streams_give_the_same_outputs(seed, policy):
    log = generated_stream(seed)
    rng = random.Random(seed)
    faults = [(s, s + rng.randint(1, 300) * 1_000_000, rng.choice(["ppi1", "ppi2"]),
               rng.choice("ABC"), rng.randrange(8), rng.randint(0, 1))
              for s in sorted(rng.randrange(2 * SECOND) for _ in range(4))]
    fast, ref = both(log, faults, policy=policy)
    whats = {e["what"] for e in fast["events"]}
    assert {"bus-contention", "strobe-floating", "address-not-decoded"} <= whats
    assert fast == ref


def both_serves(log, most=0):
    """The board process's two ways through a stream's packets: record by record
    (serve_bus_packet) and whole packets (LocomotionHost.serve_packet)."""
    plog = S.packets(log, most)
    out = []
    for serve in ("records", "packet"):
        host = S.make_host()
        reads, dones, tails = S.drive_packets(host, plog, serve)
        out.append({"reads": reads, "dones": dones, "tails": tails, **S.outputs(host)})
    return out


@pytest.mark.parametrize("most", [0, 3])
def test_whole_packets_give_what_records_give(map_stream, fuzzy_stream, most):
    for log in (map_stream, fuzzy_stream):
        records, packet = both_serves(log, most)
        assert packet["tails"] == [b"status %d" % rec[1] for rec in log if rec[0] == "e"]
        assert packet["stats"]["writes"] == sum(rec[0] == "w" for rec in log)
        assert packet == records
    assert len(packet["reads"]) > 100 and any(packet["reads"])


@pytest.mark.parametrize("seed", [1, 2])
def test_whole_packets_of_generated_streams(seed):
    records, packet = both_serves(generated_stream(seed), most=seed)
    assert {"bus-contention", "strobe-floating", "address-not-decoded"} <= {
        e["what"] for e in packet["events"]}
    assert packet == records


def test_a_cut_record_is_refused_as_record_by_record():
    host = S.make_host()
    with pytest.raises(Exception) as cut:
        host.serve_packet(S.FakeBus(), S.m.CYCLE.pack(S.m.CYCLE_WRITE, 0x80, 0x303, 10) + b"\x01")
    assert host.stats()["writes"] == 1 and type(cut.value).__name__ == "error"


def sample_on_mark_stream(seed: int = 1) -> list[tuple]:
    """Both HCTLs in position control with samples exactly on the encoders' ms marks: first every
    400 us (a sample scheduled within its quantum, after the counts: it sees the new count), then
    every 4 ms (scheduled in the quantum before, or at its first instant: it sees the old one)."""
    rng, counts = random.Random(seed), [0, 0]
    writes = {100_000: (0x0F, 0x3B),        # the sample at 1.04 ms schedules the next at 2.0 ms
              300_000: (0x05, 0x03),        # position control
              1_500_000: (0x0F, 0x18),      # 400 us from the 2.0 ms sample on
              19_900_000: (0x0F, 0xF9)}     # 4 ms from the 20.0 ms sample on
    log = []
    for q in range(10):
        t0 = q * 5_000_000
        payload = b""
        for _ in range(6):
            counts = [rng.randint(-3, 3) for _ in counts]      # small: the filter stays unclamped
            payload += S.COUNTS.pack(*counts)
        log.append(("b", t0, payload))
        for t, (reg, value) in writes.items():
            if t0 <= t < t0 + 5_000_000:
                for side in (True, False):
                    for cycle in write_cycles(side, reg, value):
                        t += 7_000
                        log.append(cycle[:3] + (t,))
        log += [("e", t0 + 5_000_000), ("d",)]
    return log


class ShiftedRig(S.Rig):
    """The encoder counts `shift` ns off their marks: a wrong order at every tie."""
    shift = 0

    def begin(self, t0, payload):
        self.sched.run_until(t0)
        step = S.COUNTS.size
        for i in range(0, len(payload) - step, step):
            counts = S.COUNTS.unpack_from(payload, i)
            self.sched.schedule_at(t0 + (i // step) * S.MS + self.shift,
                                   partial(self.board.set_encoders, *counts))
        self.sched.run_until(t0)


def motor_trace(rig) -> list:
    """Every PWM/SIGN change with its time, as the motors see them."""
    trace = []
    rig.board.on_motor = lambda side, duty, sign: trace.append((rig.sched.now, side, duty, sign))
    return trace


def rig_outputs(rig, log):
    trace = motor_trace(rig)
    reads, dones = S.drive(rig, log)
    dones = [S.m.MOTORS.pack(*d["left"], *d["right"]) if isinstance(d, dict) else d for d in dones]
    out = S.outputs(rig)
    return {"reads": reads, "dones": dones, "events": out["events"], "hctl": out["hctl"],
            "ppi": out["ppi"], "board": {k: out["stats"][k] for k in ("io_writes", "io_reads")},
            "motors": trace}


@pytest.mark.parametrize("serve", ["calls", "packet"])
def test_encoder_marks_keep_the_place_of_scheduled_counts(serve):
    log = sample_on_mark_stream()
    ref = rig_outputs(S.Rig(), log)
    host = S.make_host()
    if serve == "calls":
        got = rig_outputs(host, log)
    else:
        trace = motor_trace(host)
        reads, dones, _ = S.drive_packets(host, S.packets(log), "packet")
        out = S.outputs(host)
        got = {"reads": reads, "dones": dones, "events": out["events"], "hctl": out["hctl"],
               "ppi": out["ppi"], "board": {k: out["stats"][k] for k in ("io_writes", "io_reads")},
               "motors": trace}
    assert got == ref and len(set(ref["dones"])) > 5 and len(ref["motors"]) > 50
    for shift in (-1, 1):         # counts before / after every sample on a mark: both are wrong
        ShiftedRig.shift = shift
        assert rig_outputs(ShiftedRig(), log)["motors"] != ref["motors"]


def test_a_burst_of_writes_in_one_call_is_the_writes_one_by_one(map_stream):
    """`LocomotionHost.cycle_write_burst` (the in-process bus master's bursts): the recorded
    stream's runs of writes in calls of up to seven give the reads, PWM/SIGN, events, stats
    and chip state that `cycle_write` one by one gives."""
    def by_bursts(host, log):
        reads, dones, run = [], [], []
        for rec in log + [("end",)]:
            if rec[0] == "w" and len(run) < 7:
                run.append((rec[1], rec[2], rec[3]))
                continue
            if run:
                host.cycle_write_burst(run)
                run = []
            if rec[0] == "w":
                run.append((rec[1], rec[2], rec[3]))
            elif rec[0] == "b":
                host.begin(rec[1], rec[2])
            elif rec[0] == "e":
                host.end_quantum(rec[1])
            elif rec[0] == "d":
                dones.append(host.done())
            elif rec[0] == "r":
                reads.append(host.cycle_read(rec[1], rec[2]))
        return reads, dones
    one, burst = S.make_host(), S.make_host()
    expected = S.drive(one, map_stream)
    assert by_bursts(burst, map_stream) == expected and any(d[0] for d in expected[1])
    assert S.outputs(burst) == S.outputs(one) and burst.writes == one.writes > 16000
