"""The MicroC/OS-II-style kernel: tick formula, priorities, preemption at I/O, run_until limits."""
import pytest

from controller import ports
from controller.kernel import Kernel, KernelError, hmsm_ticks

TICK = 5_000_000


class PortIO:
    """A fake bus: records every cycle with its time; `values` maps port -> callable(t) -> byte."""

    def __init__(self, values=None):
        self.values = values or {}
        self.cycles = []

    def inportb(self, port, t):
        self.cycles.append(("in", port, t))
        fn = self.values.get(port)
        return fn(t) if fn else 0xFF

    def outportb(self, port, value, t):
        self.cycles.append(("out", port, value, t))


@pytest.mark.parametrize("hmsm, ticks", [
    ((0, 0, 0, 1), 0), ((0, 0, 0, 2), 0), ((0, 0, 0, 3), 1), ((0, 0, 0, 5), 1), ((0, 0, 0, 10), 2),
    ((0, 0, 0, 333), 67), ((0, 0, 0, 500), 100), ((0, 0, 2, 0), 400), ((0, 0, 9, 500), 1900),
    ((0, 1, 0, 0), 12000), ((1, 0, 0, 0), 720000)])
def test_hmsm_formula_of_ucos_2x(hmsm, ticks):
    assert hmsm_ticks(*hmsm, 200) == ticks


def test_delay_wakes_exactly_at_tick_boundary():
    io = PortIO()
    k = Kernel(io)

    def task(_):
        while True:
            ports.outportb(0x300, 1)
            k.OSTimeDly(1)

    k.OSTaskCreateExt(task, 20, "t")
    k.run_until(3 * TICK + 10)
    times = [c[3] for c in io.cycles]
    assert times == [0, TICK, 2 * TICK, 3 * TICK]


def test_zero_tick_delay_does_not_yield():
    io = PortIO()
    k = Kernel(io)
    order = []

    def hi(_):
        order.append("hi")
        k.OSTimeDlyHMSM(0, 0, 0, 1)          # 0 ticks at 200 Hz
        order.append("hi-again")
        k.OSTimeDly(100)

    def lo(_):
        order.append("lo")
        k.OSTimeDly(100)

    k.OSTaskCreateExt(lo, 30, "lo")
    k.OSTaskCreateExt(hi, 10, "hi")
    k.run_until(TICK)
    assert order == ["hi", "hi-again", "lo"]


def test_io_costs_cycle_time_and_run_until_stops_mid_task():
    io = PortIO()
    k = Kernel(io, io_cycle_ns=1000)
    count = [0]

    def spinner(_):
        while True:
            ports.inportb(0x30A)
            count[0] += 1

    k.OSTaskCreateExt(spinner, 20, "spin")
    k.run_until(10_500)
    # the 11th read (at 10 us) ends past the limit: the task resumes just after it
    assert count[0] == 10 and k.now_ns == 11_000 and len(io.cycles) == 11
    k.run_until(20_000)
    assert len(io.cycles) == 20 and k.now_ns == 20_000
    assert [c[2] for c in io.cycles[:3]] == [0, 1000, 2000]


def test_tick_during_io_preempts_lower_priority_task():
    io = PortIO()
    k = Kernel(io, io_cycle_ns=1000)
    seen = []

    def high(_):
        while True:
            k.OSTimeDly(1)
            seen.append(k.now_ns)
            ports.outportb(0x2F8, 0x55)

    def low(_):
        while True:
            ports.inportb(0x30A)

    k.OSTaskCreateExt(high, 11, "high")
    k.OSTaskCreateExt(low, 25, "low")
    k.run_until(3 * TICK + 1)
    assert seen == [TICK, 2 * TICK, 3 * TICK]        # I/O cycles of 1 us land exactly on the tick


def test_busy_wait_on_a_port_advances_time_and_ends():
    io = PortIO({0x30A: lambda t: 0x05 if t < 2_000_000 else 0x00})
    k = Kernel(io)
    done = []

    def task(_):
        while (ports.inportb(0x30A) & 0x05) != 0:
            pass
        done.append(k.now_ns)
        k.OSTimeDly(1000)

    k.OSTaskCreateExt(task, 16, "target")
    k.run_until(10 * TICK)
    assert done and 2_000_000 <= done[0] <= 2_001_000


def test_idle_time_jumps_to_the_next_tick():
    k = Kernel(PortIO())
    k.run_until(17_000_000)
    assert k.now_ns == 17_000_000 and k.ticks == 3


def test_duplicate_priority_is_a_configuration_error():
    k = Kernel(PortIO())
    k.OSTaskCreateExt(lambda d: None, 12, "a")
    with pytest.raises(KernelError):
        k.OSTaskCreateExt(lambda d: None, 12, "b")


def test_service_outside_a_task_is_an_error():
    k = Kernel(PortIO())
    with pytest.raises(KernelError):
        k.OSTimeDly(1)


def test_creating_a_higher_priority_task_switches_at_once():
    k = Kernel(PortIO())
    order = []

    def child(_):
        order.append("child")
        k.OSTimeDly(10)

    def parent(_):
        order.append("parent")
        k.OSTaskCreateExt(child, 5, "child")
        order.append("parent-after")
        k.OSTimeDly(10)

    k.OSTaskCreateExt(parent, 20, "parent")
    k.step_tick()
    assert order == ["parent", "child", "parent-after"]


def test_returning_task_is_deleted_and_reported():
    events = []
    k = Kernel(PortIO(), events=events.append)
    k.OSTaskCreateExt(lambda d: None, 18, "Mapping")
    k.step_tick()
    assert k.task_names() == {}
    assert events[0]["what"] == "task-returned" and events[0]["task"] == "Mapping"


def test_step_tick_runs_one_tick_at_a_time_and_start_runs_main_first():
    k = Kernel(PortIO())
    counts = []

    def worker(_):
        while True:
            counts.append(k.ticks)
            k.OSTimeDly(1)

    def main(kk):
        kk.OSTaskCreateExt(worker, 12, "worker")

    k.start(main)
    for _ in range(4):
        k.step_tick()
    assert counts == [0, 1, 2, 3] and k.now_ns == 4 * TICK


def test_spin_wait_costs_cpu_time_without_io():
    io = PortIO()
    k = Kernel(io)
    t = []

    def task(_):
        ports.spin_wait(ports.con)
        t.append(k.now_ns)
        k.OSTimeDly(5)

    k.OSTaskCreateExt(task, 20, "spin")
    k.step_tick()
    assert t == [ports.con * ports.SPIN_NS_PER_ITERATION] and io.cycles == []


# ---- Write_To_Register as one burst against the listing's call-by-call sequence ------------------
def _write_to_register_call_by_call(motor, reg_address, value):
    """Appendix 4's Write_To_Register, one outportb / spin_wait call at a time (the reference)."""
    from controller.ports import LEFT, con, ppi_control, ppi_porta, ppi_portb, ppi_portc
    ports.outportb(ppi_control, 0x80)
    bus, strobes = (ppi_portc, (0xFD, 0xFA, 0xFE, 0xFF)) if motor == LEFT else \
        (ppi_portb, (0xDF, 0xAF, 0xEF, 0xFF))
    ports.outportb(bus, reg_address)
    ports.outportb(ppi_porta, strobes[0])
    ports.spin_wait(con)
    ports.outportb(ppi_porta, strobes[1])
    ports.outportb(bus, value)
    ports.outportb(ppi_porta, strobes[2])
    ports.outportb(ppi_porta, strobes[3])


class BurstPortIO(PortIO):
    """A bus that also takes a run of writes in one call, (port, value, t) each."""

    def outportb_burst(self, cycles):
        self.cycles.extend(("out", port, value, t) for port, value, t in cycles)


def _bursts_against_ticks_and_limits(write, start_ns, step_ns, io_class=PortIO):
    """A low task writing HCTL registers back to back, a high task doing I/O at every tick (it
    preempts the writer at the first cycle boundary after the tick), the host stopping the
    kernel every `step_ns` (inside bursts too) and noting where it got control back. Ticks every
    50 us so that they fall at every point of a burst."""
    from controller.ports import LEFT, RIGHT
    io = io_class()
    k = Kernel(io, tick_hz=20_000)

    def writer(_):
        k.burn(start_ns)
        n = 0
        while True:
            write(LEFT if n % 2 else RIGHT, n & 0x3F, n & 0xFF)
            k.burn(1_234)
            n += 1

    def ticker(_):
        while True:
            ports.outportb(0x310, 0x01)
            k.OSTimeDly(1)

    k.OSTaskCreateExt(writer, 20, "writer")
    k.OSTaskCreateExt(ticker, 10, "ticker")
    t = 0
    while t < 3_000_000:
        t += step_ns
        k.run_until(t)
        io.cycles.append(("host", t, k.now_ns))
    return io.cycles, k.now_ns, k.io_cycles


@pytest.mark.parametrize("start_ns, step_ns", [(0, 3_777), (333, 3_000_000), (49_500, 1_001),
                                               (7_000, 13_000), (12_345, 250_000),
                                               (234, 14_234)])   # bursts ending at a limit
@pytest.mark.parametrize("io_class", [PortIO, BurstPortIO])
def test_write_to_register_burst_gives_the_listings_cycles_and_times(start_ns, step_ns, io_class):
    from controller.motion import Write_To_Register
    burst = _bursts_against_ticks_and_limits(Write_To_Register, start_ns, step_ns, io_class)
    reference = _bursts_against_ticks_and_limits(_write_to_register_call_by_call, start_ns, step_ns)
    assert burst == reference
    cycles = [c for c in burst[0] if c[0] == "out"]
    assert len(cycles) > 1000
    # the ticker's cycles land inside bursts at every one of its 7 cycle boundaries
    after = {cycles[i - 1][1:3] for i, c in enumerate(cycles) if c[1] == 0x310 and i > 0}
    assert len(after) >= 14
