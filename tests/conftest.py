"""Options of the conformance kit (tests/conformance): aim it at an outside device; and the
locomotion board's recorded mission streams, shared by the tests of its Python and compiled
paths (recorded once a session)."""
import pytest


def pytest_addoption(parser):
    group = parser.getgroup("conformance")
    group.addoption("--sonar-port", default=None,
                    help="serial device or pty of a sonar board to check (default: the emulator's own)")
    group.addoption("--bus", default=None,
                    help="SEQPACKET socket path of a locomotion-board bus endpoint (default: the emulator's own)")


@pytest.fixture(scope="session")
def map_stream():
    import locomotion_stream as S
    return S.record("map", "thesis-fig81", seed=1, until_s=6)     # the wheels turn from 5.0 s


@pytest.fixture(scope="session")
def fuzzy_stream():
    import locomotion_stream as S
    return S.record("fuzzy", "obstacles", seed=1, until_s=4)
