"""The controller process protocol (wire/ctlprogram.py, README "Bring your own controller").

A client written here in Python speaks it (any language can); misbehaving clients - garbage,
a short packet, time going back, a cycle beyond its quantum, a read not last, bad JSON, hanging
up, never connecting, too slow, a program that crashes - each end the mission as a failure with a
reason that says what happened, and a protocol event, never a hung run. Then the real thing:
`make sim CONTROLLER=c` with the example program, CONTROLLER=external with the runtime
connecting from outside, and the variables' checks."""
from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from controller.blackboard import Blackboard
from wire.config import RunConfig
from wire.ctlprogram import REC, ProgramLink
from wire.events import EventSink

REPO = Path(__file__).resolve().parent.parent
HAVE_GCC = shutil.which("gcc") is not None
needs_gcc = pytest.mark.skipif(not HAVE_GCC and not os.environ.get("CI"),
                               reason="needs gcc: apt-get install gcc make")
Q1, Q2 = 5_000_000, 10_000_000


class Host:
    """The port space a ProgramLink serves: cycles logged, reads answered with 0x5A."""

    def __init__(self):
        self.cycles = []
        self.events = EventSink()
        self.bb = Blackboard()
        self.bb.report = self.events
        self.packets = []
        self.bb.on_packet = lambda t, d: self.packets.append((t, d))

    def inportb(self, port, t):
        self.cycles.append(("in", port, t))
        return 0x5A

    def outportb_burst(self, cycles):
        self.cycles += [("out", p, v, t) for p, v, t in cycles]


def external(tmp_path, client, wait_s=20.0, watchdog_s=20.0):
    """A ProgramLink waiting on tmp_path/controller.sock, `client(sock)` run in a thread."""
    host = Host()
    cfg = RunConfig(controller="external", controller_wait_s=wait_s, watchdog_s=watchdog_s)
    link = ProgramLink(host, cfg, {"out_dir": str(tmp_path), "mission": "cruise"}, io_cycle_ns=1000)
    path = str(tmp_path / "controller.sock")

    def run():
        if client is None:
            return
        s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        s.connect(path)
        try:
            client(s)
        except OSError:
            pass
        finally:
            s.close()
    th = threading.Thread(target=run, daemon=True)
    th.start()
    return host, link, th


def hello(s) -> dict:
    s.send(REC.pack(ord("H"), 0, 1, 0))
    pkt = s.recv(65536)
    assert pkt[0] == ord("P")
    return dict(line.split("=", 1) for line in pkt[REC.size:].decode().splitlines())


def quantum(s) -> int:
    pkt = s.recv(65536)
    assert pkt[0] == ord("Q"), pkt
    return REC.unpack(pkt)[3]


def rec(kind, value=0, address=0, t=0) -> bytes:
    return REC.pack(ord(kind), value, address, t)


def run_two_quanta(link) -> float:
    t0 = time.monotonic()
    link.run_until(Q1)
    link.run_until(Q2)
    link.close()
    return time.monotonic() - t0


def assert_failed(host, link, *words):
    assert host.bb.mission_result is not None and host.bb.mission_result[0] == "failure"
    reason = host.bb.mission_result[1]
    assert reason.startswith("controller program: ")
    for w in words:
        assert w in reason, reason
    ev = [e for e in host.events.events if e.get("what") == "program-failed"]
    assert len(ev) == 1 and ev[0]["wire"] == "controller-program" and ev[0]["reason"] in reason
    assert link.now_ns == Q2            # the CPU went silent, the quanta went on


# ---------------------------------------------------------------------- a client that keeps the rules
def test_a_python_client_speaks_the_protocol(tmp_path):
    seen = {}

    def client(s):
        seen["params"] = hello(s)
        second = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            second.connect(str(tmp_path / "controller.sock"))
            seen["second"] = "connected"
        except OSError as exc:
            seen["second"] = type(exc).__name__
        t1 = quantum(s)
        s.send(rec("W", 0x80, 0x303, 0) + rec("W", 0x01, 0x302, 1000) + rec("R", 0, 0x2FD, 2000))
        answer = s.recv(65536)
        seen["answer"] = REC.unpack(answer)
        s.send(rec("J", t=3000) + json.dumps({"op": "console", "text": "hi\n"}).encode())
        s.send(rec("J", t=3000) + json.dumps({"op": "behaviour", "name": "cruise"}).encode())
        s.send(rec("J", t=3000) + json.dumps({"op": "packet", "d": list(range(9))}).encode())
        s.send(rec("J", t=3000) + json.dumps({"op": "report", "key": "map", "value": [1]}).encode())
        s.send(rec("W", 7, 0x300, 3000) + rec("E", t=t1))
        t2 = quantum(s)
        s.send(rec("J", t=t2) + json.dumps({"op": "result", "outcome": "success",
                                             "reason": "done"}).encode())
        s.send(rec("E", t=t2 + 500))
        seen["stop"] = s.recv(65536)[:1]
    host, link, th = external(tmp_path, client)
    link.run_until(Q1)
    link.run_until(Q2)
    link.close()
    th.join(5)
    assert link.failed is None
    assert seen["params"]["mission"] == "cruise" and seen["params"]["rt.io_cycle_ns"] == "1000"
    assert seen["answer"] == (ord("A"), 0x5A, 0x2FD, 2000)
    assert host.cycles == [("out", 0x303, 0x80, 0), ("out", 0x302, 1, 1000), ("in", 0x2FD, 2000),
                           ("out", 0x300, 7, 3000)]
    kinds = [(e["kind"], e["t"]) for e in host.events.events]
    assert ("console", 3e-06) in kinds and ("behaviour", 3e-06) in kinds
    assert host.bb.mission_result == ("success", "done")
    assert host.packets == [(3e-06, list(range(9)))] and link.reports == {"map": [1]}
    assert link.now_ns == Q2 + 500 and seen["stop"] == b"S"
    assert seen["second"] == "FileNotFoundError"        # one program at a time
    assert not (tmp_path / "controller.sock").exists()


# ---------------------------------------------------------------------- clients that break them
def bad_after_hello(*packets):
    def client(s):
        hello(s)
        quantum(s)
        for p in packets:
            s.send(p)
        time.sleep(15)
    return client


@pytest.mark.parametrize("packets,words", [
    ((b"\x99" * 12,), ("garbage", "0x99")),
    ((b"W\x01\x00\x03\x00",), ("5-byte packet",)),
    ((rec("W", 1, 0x300, 1000) * 5462,), ("over the 65536-byte limit",)),     # 65 544 bytes
    ((rec("W", 1, 0x300, 0) * 5000,) * 5, ("more than 24096 bus cycles", "it never ends")),   # one time stamp
    ((rec("W", 1, 0x300, 2000) + rec("W", 1, 0x300, 1000),), ("1000 ns", "outside")),
    ((rec("W", 1, 0x300, Q1),), ("5000000 ns", "outside")),
    ((rec("R", 0, 0x300, 0) + rec("W", 1, 0x300, 1000),), ("read record not last",)),
    ((rec("E", t=Q1 - 1),), ("before its end",)),
    ((rec("J") + b"{not json",), ("garbage after a J record",)),
    ((rec("J") + b'{"op": "launch"}',), ("unknown J op",)),
    ((rec("J") + b'{"op": "result", "outcome": "maybe"}',), ("result",)),
])
def test_a_client_that_breaks_the_rules_fails_the_mission(tmp_path, packets, words):
    host, link, _ = external(tmp_path, bad_after_hello(*packets))
    assert run_two_quanta(link) < 8          # at once, not after the silence limit (10 s)
    assert_failed(host, link, *words)


def test_a_program_that_prints_without_end_is_kept_to_its_budget_then_counted(tmp_path, monkeypatch):
    import wire.ctlprogram as ctl
    monkeypatch.setattr(ctl, "MAX_EVENT_BYTES", 10_000)
    line = rec("J", t=1000) + json.dumps({"op": "console", "text": "x" * 1000}).encode()

    def client(s):
        hello(s)
        quantum(s)
        for _ in range(500):                       # 0.5 MB of console lines in one quantum
            s.send(line)
        s.send(rec("E", t=Q1))
        quantum(s)
        s.send(rec("E", t=Q2))
        time.sleep(2)
    host, link, _ = external(tmp_path, client)
    run_two_quanta(link)
    kinds = [e["kind"] for e in host.events.events]
    assert kinds.count("console") == 10_000 // len(line)
    dropped = [e for e in host.events.events if e.get("what") == "program-events-dropped"]
    assert len(dropped) == 1 and dropped[0]["kept_bytes"] <= 10_000
    assert link.stats()["events_dropped"] == 500 - kinds.count("console")
    assert host.bb.mission_result is None and link.failed is None      # the run goes on


def test_garbage_instead_of_hello(tmp_path):
    host, link, _ = external(tmp_path, lambda s: (s.send(b"GET / HTTP/1.1\r\n"), time.sleep(15)))
    run_two_quanta(link)
    assert_failed(host, link, "not a controller program")


def test_a_client_that_hangs_up_mid_quantum(tmp_path):
    def client(s):
        hello(s)
        quantum(s)
        s.send(rec("W", 1, 0x300, 0))
    host, link, _ = external(tmp_path, client)
    assert run_two_quanta(link) < 8
    assert_failed(host, link, "hung up")
    assert host.cycles == [("out", 0x300, 1, 0)]       # what it sent before is kept


def test_a_client_that_never_connects(tmp_path):
    host, link, _ = external(tmp_path, None, wait_s=1.0)
    assert 1 <= run_two_quanta(link) < 8
    assert_failed(host, link, "no program connected", "CONTROLLER_WAIT=1 s")


def test_a_client_too_slow(tmp_path):
    def client(s):
        hello(s)
        quantum(s)
        time.sleep(15)                                  # silent beyond WATCHDOG/2 = 1 s
    host, link, _ = external(tmp_path, client, watchdog_s=2.0)
    assert 1 <= run_two_quanta(link) < 8
    assert_failed(host, link, "silent for 1 s")


@needs_gcc
def test_a_c_program_that_crashes_after_writing_its_file(tmp_path):
    from wire import cprogram
    src = tmp_path / "crash.c"
    src.write_text('#include "includes.h"\nvoid main(void) { volatile int *p = 0; '
                   'FILE *f = fopen("nodes.txt", "w"); fprintf(f, "%s\\n", rt_param("mission")); '
                   'fclose(f); printf("say \\"h\\\\i\\"\\t\u00e9\\n"); printf("two "); printf("parts\\n"); '
                   'outportb(0x300, 1); OSTimeDly(1); *p = 1; }\n')
    host = Host()
    cfg = RunConfig(controller="c", program_exe=cprogram.build(str(src)), watchdog_s=10)
    link = ProgramLink(host, cfg, {"out_dir": str(tmp_path), "mission": "edge"}, io_cycle_ns=1000)
    run_two_quanta(link)
    assert_failed(host, link, "hung up, killed by SIGSEGV")
    assert (tmp_path / "nodes.txt").read_text() == "edge\n"       # files land in the run directory
    assert [e["text"] for e in host.events.events if e["kind"] == "console"] == [
        'say "h\\i"\t\u00e9\n', "two parts\n"]                        # one event a line
    assert host.cycles == [("out", 0x300, 1, 0)]


@needs_gcc
def test_a_c_program_that_returns_to_dos_ends_quietly(tmp_path):
    from wire import cprogram
    src = tmp_path / "dos.c"
    src.write_text('#include "includes.h"\nvoid main(void) { outportb(0x300, 1); OSTimeDly(1); '
                   'printf("bye\\n"); PC_DOSReturn(); outportb(0x300, 2); }\n')
    host = Host()
    cfg = RunConfig(controller="c", program_exe=cprogram.build(str(src)), watchdog_s=10)
    link = ProgramLink(host, cfg, {"out_dir": str(tmp_path)}, io_cycle_ns=1000)
    run_two_quanta(link)
    assert link.failed is None and link.exited and host.bb.mission_result is None
    assert host.cycles == [("out", 0x300, 1, 0)] and link.now_ns == Q2
    assert [(e["kind"], e.get("what", e.get("text"))) for e in host.events.events] == [
        ("console", "bye\n"), ("protocol", "program-exited")]
    assert link.proc.returncode == 0


# ---------------------------------------------------------------------- make sim
def sim(*args, timeout=120, env=None):
    return subprocess.run([sys.executable, "-m", "wire.sim", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout, env={**os.environ, **(env or {})})


@needs_gcc
def test_make_sim_controller_c_runs_the_example_end_to_end(tmp_path):
    out = tmp_path / "run"
    r = sim("CONTROLLER=c", "PROGRAM=controller/c/examples/cruise.c", "MISSION=cruise",
            "ROOM=empty", "UNTIL=3", f"OUT={out}")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "until" and s["distance_travelled_m"] > 0.4      # 0.2 m/s forward
    assert s["bus"]["writes_by_address"]["0x303"] > 500                     # Write_To_Register
    assert s["sonar"]["packets_accepted"] >= 5
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    texts = [e["text"] for e in events if e["kind"] == "console"]
    assert texts[0] == "cruise.c: mission cruise, seed 1\n" and texts[1].startswith("sonar ")
    assert (out / "bus.asc").stat().st_size > 10000 and len((out / "sonar.csv").read_text().splitlines()) >= 6
    assert [p["exit_code"] for p in s["processes"]] == [0] * 5


@needs_gcc
def test_make_sim_controller_external_with_the_runtime_connecting(tmp_path):
    """TRACE=0: the run keeps no traces, the socket is still OUT/controller.sock as printed."""
    from wire import cprogram
    exe = cprogram.build(str(REPO / "controller/c/examples/cruise.c"))
    out = tmp_path / "ext"
    p = subprocess.Popen([sys.executable, "-m", "wire.sim", "CONTROLLER=external", "MISSION=cruise",
                          "ROOM=empty", "UNTIL=2", "TRACE=0", f"OUT={out}"], cwd=REPO, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    line = ""
    while "controller program:" not in line:
        line = p.stdout.readline()
        assert line, p.stderr.read()
    sock = line.split(" on ")[1].split()[0]
    assert sock == str(out / "controller.sock")
    assert line.startswith(f"controller program: waiting 60 s (CONTROLLER_WAIT) for a program on {sock}")
    client = subprocess.run([exe, sock], capture_output=True, text=True, timeout=60)
    rest, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert client.returncode == 0, client.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["distance_travelled_m"] > 0.2 and not (out / "controller.sock").exists()


def test_a_run_nobody_connects_to_ends_as_a_failure(tmp_path):
    from wire.inproc import run_inprocess
    t0 = time.monotonic()
    s = run_inprocess("cruise", "empty", seed=1, until_s=5, out_dir=tmp_path, controller="external",
                      controller_wait_s=1.0)
    assert time.monotonic() - t0 < 60
    assert s["outcome"] == "failure" and s["reason"] == (
        f"controller program: no program connected to {tmp_path}/controller.sock within "
        f"CONTROLLER_WAIT=1 s")
    assert s["virtual_seconds"] == 0.005                 # stopped at the first quantum
    assert not (tmp_path / "controller.sock").exists()


@pytest.mark.parametrize("args,words", [
    (("CONTROLLER=rust",), "CONTROLLER='rust': must be python"),
    (("PROGRAM=controller/c/examples/cruise.c",), "only with CONTROLLER=c"),
    (("CONTROLLER=c", "PROGRAM=/nonexistent.c"), "no such file"),
    (("CONTROLLER=external", "CONTROLLER_WAIT=0"), "CONTROLLER_WAIT"),
])
def test_bad_controller_variables(args, words):
    r = sim(*args)
    assert r.returncode == 2 and words in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_no_compiler_says_what_to_install(tmp_path):
    r = sim("CONTROLLER=c", "PROGRAM=controller/c/examples/cruise.c", f"OUT={tmp_path / 'x'}",
            env={"CC": "/nonexistent/gcc"})
    assert r.returncode == 2 and r.stderr.strip() == (
        "sim: CONTROLLER=c needs a C compiler (/nonexistent/gcc not found): apt-get install gcc make")


@needs_gcc
def test_a_program_that_does_not_compile(tmp_path):
    src = tmp_path / "broken.c"
    src.write_text("void main(void) { int x; }\n")          # -Wall -Werror: unused variable
    r = sim("CONTROLLER=c", f"PROGRAM={src}", f"OUT={tmp_path / 'x'}")
    assert r.returncode == 2 and "unused variable" in r.stderr
    assert r.stderr.strip().splitlines()[-1] == f"sim: PROGRAM={src}: does not build with the runtime (compiler output above)"


@needs_gcc
def test_ctrl_c_while_the_program_builds_is_one_line_and_nothing_started(tmp_path):
    """Ctrl-C before the run starts (here during the C build) once ended in a KeyboardInterrupt
    traceback; now one line, exit 1, no run directory."""
    import signal
    prog = tmp_path / f"ctrlc{os.getpid()}"
    shutil.copytree(REPO / "controller" / "c" / "thesis", prog)
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "wire.sim", "MISSION=cruise", "ROOM=empty", "UNTIL=2",
                          "CONTROLLER=c", f"PROGRAM={prog}", f"OUT={out}"], cwd=REPO,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not subprocess.run(["pgrep", "-f", f"C_PROGRAM={prog}"], capture_output=True).stdout:
            assert time.monotonic() < deadline and p.poll() is None, "the build never started"
            time.sleep(0.01)
        p.send_signal(signal.SIGINT)                      # while make builds the program
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
        deadline = time.monotonic() + 60                  # the compiler make left finishes
        while subprocess.run(["pgrep", "-f", str(prog)], capture_output=True).stdout and time.monotonic() < deadline:
            time.sleep(0.05)
        (REPO / "build" / "c" / prog.name).unlink(missing_ok=True)
    assert p.returncode == 1, err
    assert err.splitlines()[-1] == "sim: interrupted before the run started; nothing was started", err
    assert "Traceback" not in err and not out.exists()
