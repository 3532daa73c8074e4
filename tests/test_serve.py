"""`python -m wire.serve`: a board on its own starts, answers, and ends cleanly whatever ends it,
and no client can crash it, hang it, run it away or make it grow (issue 12)."""
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wire import messages as m
from wire.channel import Channel
from wire.endpoint import MAX_PACKET, MAX_STEP_NS
from wire.serve import LiveLine

ROOT = Path(__file__).resolve().parents[1]
W, R, E = m.CYCLE_WRITE, m.CYCLE_READ, m.CYCLE_END


def serve(*args):
    return subprocess.Popen([sys.executable, "-m", "wire.serve", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def rec(kind, t, address=0x300, value=0):
    return m.CYCLE.pack(kind, value, address, t)


def connect(path):
    s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    s.connect(str(path))
    s.settimeout(10)
    return s


def stop(p):
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=20)
    return p.returncode, err


def test_the_locomotion_board_answers_and_removes_its_socket_on_sigterm(tmp_path):
    path = tmp_path / "bus.sock"
    p = serve("locomotion", "--bus", str(path))
    assert p.stdout.readline().split() == ["bus", str(path)]
    ch = Channel.connect(str(path))
    ch.send(m.CYCLE.pack(m.CYCLE_WRITE, 0x80, 0x303, 1000) + m.CYCLE.pack(m.CYCLE_WRITE, 0x5A, 0x301, 2000))
    ch.send(m.CYCLE.pack(m.CYCLE_READ, 0, 0x301, 3000))
    assert ch.recv() == b"\x5a"
    code, err = stop(p)
    assert code == 0 and not path.exists()
    assert err.strip().splitlines() == ["serve: client 1: cut off: the server was stopped after 2 packets, "
                                        "3 cycles, t = 3000 ns; 0 events"]
    ch.close()


def test_the_sonar_board_ends_at_until_and_closes_its_pty():
    p = serve("sonar", "--speed", "0", "--until", "2")
    kind, pty = p.stdout.readline().split()
    assert kind == "pty" and pty.startswith("/dev/pts/")
    assert p.wait(timeout=30) == 0


def test_bad_arguments_are_one_line_and_exit_2(tmp_path):
    p = serve("locomotion")
    assert p.wait(timeout=30) == 2 and "--bus" in p.stderr.read()
    bad = tmp_path / "f.toml"
    bad.write_text('[[fault]]\nid = "x"\nwire = "nowhere"\nkind = "stall"\n')
    p = serve("sonar", "--room", "nowhere")
    assert p.wait(timeout=30) == 2 and "not a shipped room" in p.stderr.read()
    p = serve("sonar", "--faults", str(bad))
    err = p.stderr.read()
    assert p.wait(timeout=30) == 2 and len(err.strip().splitlines()) == 1 and "unknown wire" in err


def test_the_light_board_converts_the_volts_it_was_given(tmp_path):
    """The listing's sequence (a dummy write to 0x310+n, a read >= 72.5 us later) on the board on
    its own: IN0 = the right LDR at 1.0 V -> 51, IN1 = the left at 4.0 V -> 205, D0-D7 reversed."""
    from emulators.boards.light import reverse_bits
    path = tmp_path / "light.sock"
    p = serve("light", "--bus", str(path), "--ldr", "4.0,1.0", "--once")
    assert p.stdout.readline().split() == ["bus", str(path)]
    ch = Channel.connect(str(path))
    codes = []
    for n, t in ((0, 1_000), (1, 300_000)):
        ch.send(m.CYCLE.pack(m.CYCLE_WRITE, 0, 0x310 + n, t))
        ch.send(m.CYCLE.pack(m.CYCLE_READ, 0, 0x310 + n, t + 150_000))
        codes.append(reverse_bits(ch.recv()[0]))
    ch.close()
    assert p.wait(timeout=10) == 0 and not path.exists()         # --once: ends with its client
    assert codes == [51, 205]                         # 1.0 V and 4.0 V: round(V / 5 * 256)


# ------------------------------------------------------------------------------ abusive clients
ABUSE = {                                   # packet -> the error code its client is told
    "garbage": (b"\xde\xad\xbe\xef" * 3, "unknown-kind"),
    "not-whole-records": (rec(W, 1) + b"\x01", "packet-length"),
    "over-64-KiB": (rec(W, 1) * (MAX_PACKET // 12 + 1), "packet-oversize"),
    "unknown-kind": (rec(W, 1) + rec(ord("Q"), 2), "unknown-kind"),
    "records-after-E": (rec(E, 10) + rec(W, 11), "after-end"),
    "records-after-R": (rec(R, 10) + rec(W, 11), "after-end"),
    "time-backwards": (rec(W, 100) + rec(W, 99), "time-backwards"),
    "time-negative": (rec(W, -5), "time-negative"),
    "absurd-E": (rec(E, 2**63 - 1), "time-horizon"),
    "E-over-60-s": (rec(E, 1 + MAX_STEP_NS + 1), "time-step"),     # the board stands at 1 ns
}


@pytest.fixture(scope="module")
def locomotion(tmp_path_factory):
    path = tmp_path_factory.mktemp("serve") / "bus.sock"
    p = serve("locomotion", "--bus", str(path))
    assert p.stdout.readline().split() == ["bus", str(path)]
    yield p, path
    if p.poll() is None:
        p.kill()
        p.wait()


def serves(path) -> bool:
    """A new client gets the 8255's latch back: the server is alive and serving."""
    s = connect(path)
    try:
        s.send(rec(W, 1, 0x303, 0x80) + rec(W, 2, 0x301, 0x3C))
        s.send(rec(R, 3, 0x301))
        return s.recv(16) == b"\x3c"
    finally:
        s.close()


@pytest.mark.parametrize("case", sorted(ABUSE))
def test_a_broken_packet_is_an_error_notice_and_a_closed_connection(locomotion, case):
    p, path = locomotion
    pkt, code = ABUSE[case]
    s = connect(path)
    s.send(rec(W, 1, 0x303, 0x80))                  # a good packet first: served, then the bad one
    s.send(pkt)
    notice = s.recv(4096)
    assert notice.startswith(f"!error {code}: ".encode()), notice
    assert s.recv(4096) == b""                     # then EOF
    s.close()
    assert serves(path) and p.poll() is None       # the next client is served at once


def test_the_server_reports_each_client_in_one_line_and_never_a_traceback(locomotion):
    p, path = locomotion
    assert serves(path)
    code, err = stop(p)
    assert code == 0 and not path.exists()
    assert "Traceback" not in err
    errors = [ln for ln in err.splitlines() if " error " in ln]
    assert len(errors) == len(ABUSE)              # this module's broken packets, one line each
    for _, want in ABUSE.values():
        assert any(f"error {want}: " in ln for ln in errors)


def test_a_second_client_is_refused_at_once_and_the_first_goes_on(tmp_path):
    path = tmp_path / "bus.sock"
    p = serve("locomotion", "--bus", str(path))
    p.stdout.readline()
    first = connect(path)
    first.send(rec(W, 1, 0x303, 0x80) + rec(W, 2, 0x302, 0x77))
    t0 = time.monotonic()
    second = connect(path)
    assert second.recv(256).startswith(b"!busy: ") and second.recv(256) == b""
    assert time.monotonic() - t0 < 5
    first.send(rec(R, 3, 0x302))
    assert first.recv(16) == b"\x77"
    first.close()
    code, err = stop(p)
    assert code == 0 and "refused a second client while serving client 1" in err


def test_a_flood_of_clients_is_refused_in_bounded_lines_while_the_first_is_served(tmp_path):
    path = tmp_path / "bus.sock"
    p = serve("locomotion", "--bus", str(path), "--once")
    p.stdout.readline()
    first = connect(path)
    first.send(rec(W, 1, 0x303, 0x80))
    for _ in range(300):
        s = connect(path)
        assert s.recv(256).startswith(b"!busy: ")
        s.close()
    first.send(rec(W, 2, 0x302, 0x12) + rec(R, 3, 0x302))
    assert first.recv(16) == b"\x12"
    first.close()
    _, err = p.communicate(timeout=30)
    lines = err.strip().splitlines()
    assert p.returncode == 0 and len(lines) == 11, lines
    assert lines[-1].endswith(", 300 clients refused so far") and "only counted" in lines[-2]


def test_with_once_the_server_ends_after_its_client_even_a_bad_one(tmp_path):
    path = tmp_path / "bus.sock"
    p = serve("locomotion", "--bus", str(path), "--once")
    p.stdout.readline()
    s = connect(path)
    s.send(b"\x00" * 5)
    assert s.recv(256).startswith(b"!error packet-length")
    assert p.wait(timeout=20) == 0 and not path.exists()
    s.close()


def test_a_client_that_never_reads_its_answers_is_closed_not_waited_for(tmp_path):
    path = tmp_path / "bus.sock"
    p = serve("locomotion", "--bus", str(path))
    p.stdout.readline()
    s = connect(path)
    sent = 0
    with pytest.raises((BrokenPipeError, ConnectionResetError)):
        while sent < 2000:                          # reads whose answers are never taken
            sent += 1
            s.send(rec(R, sent * 1000, 0x301))
    s.close()
    assert serves(path)
    code, err = stop(p)
    assert code == 0 and "error answers-unread" in err


def test_300000_writes_to_an_undecoded_address_are_counted_not_kept(tmp_path):
    """Each is a protocol event: the first --max-events go to the file, the rest are counted, and
    the server's memory does not grow with them (it once kept all: +100 MB)."""
    path, events = tmp_path / "bus.sock", tmp_path / "events.jsonl"
    p = serve("locomotion", "--bus", str(path), "--events", str(events), "--max-events", "20", "--once")
    p.stdout.readline()
    s = connect(path)
    per = MAX_PACKET // 12
    t = 0
    rss0 = None
    for n in range(0, 300_000, per):
        s.send(b"".join(rec(W, t + i, 0x318, 0x55) for i in range(min(per, 300_000 - n))))
        t += per
        if rss0 is None:
            rss0 = rss_kb(p.pid)
    s.send(rec(R, t, 0x318))
    assert s.recv(16) == b"\xff"                  # nobody decodes 0x318: the bus floats
    rss1 = rss_kb(p.pid)
    s.close()
    _, err = p.communicate(timeout=60)
    code = p.returncode
    lines = events.read_text().splitlines()
    assert code == 0 and len(lines) == 20 and '"address-not-decoded"' in lines[0]
    assert '300001 events, 299981 past --max-events=20 only counted: {"address-not-decoded": 299981}' in err
    assert rss1 - rss0 < 20_000, (rss0, rss1)


def rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


@pytest.mark.parametrize("args, says", [
    (["sonar", "--speed", "nan"], "--speed='nan'"),
    (["sonar", "--speed", "-1"], "--speed='-1'"),
    (["sonar", "--speed", "1e-300"], "--speed='1e-300'"),
    (["sonar", "--until", "inf"], "--until='inf'"),
    (["sonar", "--until", "-2"], "--until='-2'"),
    (["sonar", "--seed", "1e3"], "--seed='1e3'"),
    (["sonar", "--seed", "99999999999999999999"], "--seed="),
    (["sonar", "--bus", "/tmp/x.sock"], "--bus: not an option of the sonar board"),
    (["sonar", "--max-events", "-1"], "--max-events='-1'"),
    (["locomotion", "--bus", "/tmp/b.sock", "--ldr", "1,2"], "--ldr: not an option of the locomotion board"),
    (["locomotion", "--bus", "/tmp/b.sock", "--speed", "2"], "--speed: not an option"),
    (["light", "--bus", "/tmp/b.sock", "--ldr", "nan,1"], "--ldr="),
    (["light", "--bus", "/tmp/b.sock", "--ldr", "6,1"], "--ldr="),
    (["light", "--bus", "/tmp/b.sock", "--ldr", "1"], "--ldr="),
    (["locomotion", "--bus", "/tmp/" + "x" * 120], "107-byte limit"),
    (["locomotion", "--bus", "/nonexistent-dir/b.sock"], "no such directory"),
    (["locomotion", "--bus", "/tmp/b.sock", "--events", "/nonexistent-dir/e"], "--events="),
    (["locomotion", "--bus", "/tmp/b.sock", "--bogus"], "unrecognized arguments: --bogus"),
    (["robot"], "invalid choice: 'robot'"),
])
def test_each_bad_option_is_one_line_and_exit_2_before_anything_starts(args, says):
    p = serve(*args)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 2 and out == "", (out, err)
    assert len(err.strip().splitlines()) == 1 and err.startswith("serve: ") and says in err, err


def test_bus_refuses_a_file_that_is_not_a_socket_and_a_live_server(tmp_path):
    plain = tmp_path / "bus.sock"
    plain.write_text("keep me")
    p = serve("locomotion", "--bus", str(plain))
    assert p.wait(timeout=30) == 2 and "is not a socket" in p.stderr.read()
    assert plain.read_text() == "keep me"
    live = tmp_path / "live.sock"
    first = serve("locomotion", "--bus", str(live))
    first.stdout.readline()
    second = serve("locomotion", "--bus", str(live))
    assert second.wait(timeout=30) == 2 and "another server is listening" in second.stderr.read()
    assert serves(live)
    assert stop(first)[0] == 0


# ------------------------------------------------------------------------------ the sonar line
def read_all(fd: int) -> bytes:
    """Everything a non-blocking pty holds (its buffers pass bytes on in steps)."""
    got, idle = b"", 0
    while idle < 20:
        try:
            got += os.read(fd, 1 << 16)
            idle = 0
        except BlockingIOError:
            idle += 1
            time.sleep(0.01)
    return got


def test_the_sonar_line_drops_its_oldest_bytes_when_nobody_reads_and_never_blocks():
    line = LiveLine()
    try:
        chunk = bytes(range(256)) * 4
        t0 = time.monotonic()
        for _ in range(200):                      # 200 KiB into a pty nobody reads (it holds ~20)
            line.write(chunk)
        assert time.monotonic() - t0 < 10 and line.dropped > 100_000
        line.write(b"S123E")
        fd = os.open(line.path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
        try:
            got = read_all(fd)
        finally:
            os.close(fd)
        assert got.endswith(b"S123E") and len(got) + line.dropped == 200 * len(chunk) + 5
    finally:
        line.close()


def test_a_reader_that_closes_the_servers_output_does_not_end_the_serving(tmp_path):
    """`python -m wire.serve ... 2>&1 | head -1`: the server once died at its first client line."""
    path = tmp_path / "bus.sock"
    p = subprocess.Popen([sys.executable, "-m", "wire.serve", "locomotion", "--bus", str(path)], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        assert p.stdout.readline().startswith(b"bus ")
        p.stdout.close()
        for _ in range(3):                        # each bad client is a line to the closed pipe
            s = connect(path)
            s.send(b"x" * 13)
            assert s.recv(200).startswith(b"!error packet-length")
            s.close()
        s = connect(path)
        s.send(rec(R, 5))
        assert s.recv(10) == b"\xff"               # the next client is served
        s.close()
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=20) == 0
    finally:
        if p.poll() is None:
            p.kill()
