"""Light board: the listing's write / 1 ms / read sequence, reversed data lines, mirrors, timing."""
import copy

import pytest

from emulators import platform as platform_file

from emulators.boards.light import IOW_PULSE_NS, LightBoard, reverse_bits
from wire.events import EventSink
from wire.sched import MS, Scheduler


def lsb2msb(ch):                                   # App. 4, as the controller does it
    num = 0
    for i in range(8):
        if ch & (1 << i):
            num |= 0x80 >> i
    return num


def wiring(channels):
    plat = copy.deepcopy(platform_file.load())
    plat["light"]["channels"] = channels
    return plat


# These tests drive IN0 as the first voltage of set_ldr_volts, so they wire IN0 to the left LDR;
# the shipped platform.toml wires IN0 to the right one (see the test at the end of the file).
LEFT_ON_IN0 = {"0": "left_LDR", "1": "right_LDR"}


def make():
    sched = Scheduler()
    events = EventSink(sched)
    return sched, events, LightBoard(sched, events, wiring(LEFT_ON_IN0))


def follow_light_read(sched, board, address):
    """outportb(adc_inN, 0); OSTimeDlyHMSM(0,0,0,1); Lsb2Msb(inportb(adc_inN))"""
    board.io_write(address, 0x00)
    sched.run_until(sched.now + 1 * MS)
    return lsb2msb(board.io_read(address))


def test_follow_light_sequence_returns_each_ldr():
    sched, events, board = make()
    board.set_ldr_volts(3.47, 1.0)
    assert follow_light_read(sched, board, 0x310) == 178        # thesis 3.9.2: 178 = 3.47 V
    assert follow_light_read(sched, board, 0x311) == 51
    assert [e for e in events.events if e["kind"] == "protocol"] == []


@pytest.mark.parametrize("volts, code", [(0.0, 0), (2.5, 128), (5.0, 255)])
def test_ratiometric_values_through_the_board(volts, code):
    sched, _, board = make()
    board.set_ldr_volts(volts, 0.0)
    assert follow_light_read(sched, board, 0x310) == code


def test_data_lines_are_reversed_on_the_bus():
    sched, _, board = make()
    board.set_ldr_volts(5.0 / 256, 0.0)                         # code 0x01
    board.io_write(0x310, 0)
    sched.run_until(1 * MS)
    assert board.io_read(0x310) == 0x80
    board.set_ldr_volts(4.0, 0.0)                               # code 205 = 0xCD
    board.io_write(0x310, 0)
    sched.run_until(2 * MS)
    assert board.io_read(0x310) == reverse_bits(0xCD) == 0xB3


def test_address_lines_select_the_channel_and_mirror_the_segment():
    sched, _, board = make()
    board.set_ldr_volts(1.0, 4.0)
    board.io_write(0x311, 0xAA)                                 # A0 = 1: IN1, data ignored
    sched.run_until(1 * MS)
    assert board.adc.channel == 1
    assert lsb2msb(board.io_read(0x317)) == 205                 # OE does not look at A0-A2
    board.io_write(0x315, 0)                                    # IN5: unconnected, 0 V
    sched.run_until(2 * MS)
    assert board.adc.channel == 5 and board.io_read(0x310) == 0



def test_an_address_outside_the_segment_floats_and_is_reported():
    sched, events, board = make()
    before = board.counts["reads"], board.counts["writes"], board.adc.channel
    assert board.io_read(0x318) == 0xFF and board.io_read(0x300) == 0xFF
    board.io_write(0x300, 0x12)
    assert (board.counts["reads"], board.counts["writes"], board.adc.channel) == before
    seen = [e for e in events.events if e.get("what") == "address-not-decoded"]
    assert [e["address"] for e in seen] == [0x318, 0x300, 0x300]


def test_eoc_timing_after_a_bus_write():
    sched, _, board = make()
    board.set_ldr_volts(2.5, 0.0)
    sched.run_until(100_000)
    board.io_write(0x310, 0)
    assert board.adc.EOC == 0
    sched.run_until(100_000 + IOW_PULSE_NS)                     # START falls at 100.5 us
    end = 104_000 + 64_000                                      # next 8 us boundary + 64 clocks
    assert board.adc.conversion_end_ns == end
    sched.run_until(end - 1)
    assert board.adc.EOC == 0
    sched.run_until(end)
    assert board.adc.EOC == 1
    assert lsb2msb(board.io_read(0x310)) == 128


def test_read_too_early_returns_previous_value_and_reports():
    sched, events, board = make()
    board.set_ldr_volts(1.0, 0.0)
    assert follow_light_read(sched, board, 0x310) == 51
    board.set_ldr_volts(4.0, 0.0)
    board.io_write(0x310, 0)
    sched.run_until(sched.now + 10_000)
    assert lsb2msb(board.io_read(0x310)) == 51
    what = [e["what"] for e in events.events if e["kind"] == "protocol"]
    assert what == ["read-during-conversion"]
    assert board.stats()["reads_during_conversion"] == 1


def test_peek_has_no_side_effects_and_stats_count():
    sched, events, board = make()
    board.set_ldr_volts(2.5, 0.0)
    follow_light_read(sched, board, 0x310)
    assert board.peek(0x310) == 0x01
    assert board.stats() == {"reads": 1, "writes": 1, "conversions": 1, "abandoned": 0,
                             "reads_during_conversion": 0}


def test_shipped_wiring_makes_the_listings_zero_tick_reads_see_each_ldr_on_its_side():
    """OSTimeDlyHMSM(0,0,0,1) is 0 ticks at 200 Hz: each read follows its START by ~1 us and
    returns the previous conversion, so chl reads IN1 and chr IN0 (platform.toml explains)."""
    sched = Scheduler()
    board = LightBoard(sched, EventSink(sched))
    board.set_ldr_volts(3.47, 1.0)                             # left bright, right dark
    for _ in range(2):                                          # Follow_Light's loop
        board.io_write(0x310, 0)
        sched.run_until(sched.now + 1_000)
        chl = lsb2msb(board.io_read(0x310))
        sched.run_until(sched.now + 10 * MS)
        board.io_write(0x311, 0)
        sched.run_until(sched.now + 1_000)
        chr_ = lsb2msb(board.io_read(0x311))
        sched.run_until(sched.now + 333 * MS)
    assert (chl, chr_) == (178, 51)
