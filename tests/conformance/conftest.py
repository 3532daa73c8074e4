"""Targets of the conformance kit: the device given by --sonar-port / --bus, or else the project's
own board started on its own (`python -m wire.serve`) for the session and stopped after it.

Only what was aimed at runs: with --sonar-port (SONAR_PORT) alone the locomotion-bus tests are
skipped, with --bus (BUS) alone the sonar-stream ones, each with a reason saying so (pytest -rs),
and the session header says what the kit is aimed at. With neither, both run on the built-in boards.
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from wire import messages as m
from wire.channel import Channel

ROOT = Path(__file__).resolve().parents[2]
ISA_CYCLE_NS = 1000


AIMS = {"test_sonar_stream.py": ("--sonar-port", "SONAR_PORT"), "test_locomotion_bus.py": ("--bus", "BUS")}


def _aimed(config) -> dict[str, str | None]:
    return {opt: config.getoption(opt) for opt, _ in AIMS.values()}


def pytest_report_header(config):
    given = {k: v for k, v in _aimed(config).items() if v}
    if not given:
        return "conformance: aimed at the built-in boards (python -m wire.serve)"
    return "conformance: aimed at " + ", ".join(f"{k} {v}" for k, v in given.items()) + \
        "; only those tests run"


def pytest_collection_modifyitems(config, items):
    """Aimed at one device only: the other kind's tests are skipped, not run on a built-in board."""
    aimed = _aimed(config)
    if not any(aimed.values()):
        return
    for item in items:
        opt, var = AIMS.get(item.path.name, (None, None))
        if opt and not aimed[opt]:
            given = " and ".join(f"{o}" for o, v in aimed.items() if v)
            item.add_marker(pytest.mark.skip(reason=f"not aimed at: only {given} given; {opt} / {var} "
                                                    "aims these at a device (neither: the built-in boards)"))


def _serve(*args):
    p = subprocess.Popen([sys.executable, "-m", "wire.serve", *args], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    ready = p.stdout.readline().split()
    if len(ready) != 2:
        p.kill()
        raise RuntimeError(f"wire.serve {args[0]} did not start")
    return p, ready[1]


def _stop(p):
    p.terminate()
    try:
        p.wait(timeout=10)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()


@pytest.fixture(scope="session")
def sonar_port(request):
    given = request.config.getoption("--sonar-port")
    if given:
        yield given
        return
    board = os.environ.get("CONFORMANCE_SONAR")          # firmware: the 8051 core's board
    p, path = _serve("sonar", "--speed", "1", *(["--sonar", board] if board else []))
    yield path
    _stop(p)


class BusClient:
    """A bus master on a bus endpoint: the run's cycle records, with its own virtual clock."""

    def __init__(self, path: str):
        self.ch = Channel.connect(path, "bus")
        self.t = 0

    def io_write(self, address: int, value: int) -> None:
        self.t += ISA_CYCLE_NS
        self.ch.send(m.CYCLE.pack(m.CYCLE_WRITE, value & 0xFF, address, self.t))

    def io_read(self, address: int) -> int:
        self.t += ISA_CYCLE_NS
        self.ch.send(m.CYCLE.pack(m.CYCLE_READ, 0, address, self.t))
        return self.ch.recv()[0]

    def wait(self, ns: int) -> None:
        self.t += ns
        self.ch.send(m.CYCLE.pack(m.CYCLE_END, 0, 0, self.t))

    def close(self) -> None:
        self.ch.close()


@pytest.fixture(scope="session")
def bus_endpoint(request, tmp_path_factory):
    given = request.config.getoption("--bus")
    if given:
        yield given
        return
    p, path = _serve("locomotion", "--bus", str(tmp_path_factory.mktemp("bus") / "bus.sock"))
    yield path
    _stop(p)


@pytest.fixture(scope="session")
def bus(bus_endpoint):
    """One bus master for the session: virtual time only goes forward on an endpoint."""
    client = BusClient(bus_endpoint)
    yield client
    client.close()
