"""Watching a run (wire/view.py, wire/tap.py, wire/control.py), without a browser: the replay's data
is the run directory's, a live run with the page watching and controlled makes the same traces
as one without, a fault injected live replays exactly with FAULTS=<run>/faults.toml, and clients
that misbehave cost the run nothing. (tests/test_view_browser.py drives the page itself.)"""
from __future__ import annotations

import csv
import json
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from wire.config import ConfigError, from_variables
from wire.control import check_command
from wire.console import ConsoleProgress
from wire.view import PAGE, Server, make_app, replay_payload

ROOT = Path(__file__).resolve().parents[1]
TRACES = ("bus.asc", "serial.log", "events.jsonl", "sonar.csv", "trajectory.csv")


def sim(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "wire.sim", *args], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


def wait_for(path: Path, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.05)


def post(url: str, body: bytes) -> tuple[int, dict]:
    req = urllib.request.Request(url, data=body, method="POST")
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def world_t(view: str, timeout: float = 30.0) -> float:
    """The world's virtual time as the page's stream gives it (once the world has started)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(view + "api/stream", timeout=5) as r:
                for line in r:
                    if line.startswith(b"data:"):
                        msg = json.loads(line[5:])
                        if msg.get("world"):
                            return msg["world"]["t"]
        except TimeoutError:
            continue
    raise AssertionError("no world update")


def test_variables_are_switches_and_commands_are_checked():
    cfg = from_variables({"VIEW": "1", "PAUSED": "1", "CONSOLE": "1"})
    assert cfg.view and cfg.paused and cfg.console
    for name in ("VIEW", "PAUSED", "CONSOLE"):
        with pytest.raises(ConfigError, match=f"{name}='2': must be 1 or 0"):
            from_variables({name: "2"})
    assert check_command({"cmd": "step"}) == {"cmd": "step", "quanta": 1}
    assert check_command({"cmd": "speed", "speed": 2}) == {"cmd": "speed", "speed": 2.0}
    for bad in ({}, [], {"cmd": "format-disk"}, {"cmd": "speed", "speed": 1e9},
                {"cmd": "speed", "speed": float("nan")}, {"cmd": "step", "quanta": 0},
                {"cmd": "fault", "wire": "isa-bus", "kind": "glitch"},       # not a world wire
                {"cmd": "fault", "wire": "sonar-echo", "kind": "stall"},
                {"cmd": "fault", "wire": "motor-left", "kind": "stall", "start": 3}):
        with pytest.raises(ConfigError):
            check_command(bad)


def test_progress_line_gives_limit_percent_eta_and_rtf():
    p = ConsoleProgress(Path("/nonexistent"), 120.0, tty=False)
    line = p.line(30.0, "", 10.0)
    assert "t =    30.0 / 120 s virtual ( 25.0 %)" in line
    assert "ETA 0:30" in line and "3.0x real time" in line
    assert p.line(30.0, "paused", 10.0).endswith("paused")
    long_run = ConsoleProgress(Path("/nonexistent"), 900.0, tty=False)
    assert "ETA --:--" in long_run.line(0.03, "", 1.0)      # start-up, not a rate: no 26 h ETA
    assert "ETA 1:39" in long_run.line(9.0, "", 1.0)      # (900 - 9) / 9x


def test_replay_serves_the_run_directory_files(tmp_path):
    from wire.inproc import run_inprocess
    out = tmp_path / "run"
    run_inprocess("wander", "empty", seed=1, until_s=3, out_dir=out)
    data = replay_payload(out)
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.reader(fh))[1:]
    assert [[f"{r[0]:.1f}", f"{r[1]:.4f}", f"{r[2]:.4f}", f"{r[3]:.2f}", r[4]] for r in data["trajectory"]] == rows
    with open(out / "sonar.csv") as fh:
        assert [[float(r[0]), *map(int, r[1:])] for r in list(csv.reader(fh))[1:]] == data["sonar"]
    assert len(data["events"]) == len((out / "events.jsonl").read_text().splitlines())
    assert data["room"]["walls"] and len(data["mounts"]) == 9
    server = Server(make_app(data)).start()
    try:
        assert server.url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(server.url, timeout=5) as r:
            assert b'<svg id="room"' in r.read()
        with urllib.request.urlopen(server.url + "api/run", timeout=5) as r:
            assert json.loads(r.read())["trajectory"] == json.loads(json.dumps(data["trajectory"]))
        assert post(server.url + "api/control", b'{"cmd": "pause"}')[0] == 404
    finally:
        server.stop()
    bad = subprocess.run([sys.executable, "-m", "wire.view", str(tmp_path / "nothing")],
                         capture_output=True, text=True, cwd=ROOT, timeout=30)
    assert bad.returncode == 2 and bad.stderr.startswith("view: ") and len(bad.stderr.splitlines()) == 1


def test_replay_numbers_map_nodes_as_location_map_and_says_how_many_events_it_loaded(tmp_path):
    """A closed map's last node events are its first nodes met again (the mapping behaviour
    numbers every landmark it meets): the replay gets location.map's numbers and which marks are
    revisits, as trajectory.png draws them, not 0..N+2; and how many of the events it loaded."""
    from controller.blackboard import Node
    from controller.mapfile import location_map_bytes
    from wire.inproc import run_inprocess
    out = tmp_path / "run"
    run_inprocess("wander", "empty", seed=1, until_s=3, out_dir=out)
    (out / "location.map").write_bytes(location_map_bytes(3, [Node(1, 1, 40, 2, 30), Node(0, 2, 50, 0, 40),
                                                              Node(1, 0, 30, 1, 50)]))
    with open(out / "events.jsonl", "a") as fh:
        for k, kind in enumerate(("concave", "convex", "concave", "concave", "convex")):
            fh.write(json.dumps({"t": 1.0 + 0.3 * k, "kind": "node", "node": k, "type": kind,
                                 "distance_to_previous": 10 * k}) + "\n")
    data = replay_payload(out)
    assert [(n["node"], n["type"], n["met_again"]) for n in data["nodes"]] == \
        [("0", "concave", False), ("1", "convex", False), ("2", "concave", False),
         ("0", "concave", True), ("1", "convex", True)]
    n_lines = len((out / "events.jsonl").read_text().splitlines())
    assert data["events_total"] == data["events_shown"] == n_lines
    page = PAGE.read_text()
    assert "info.nodes.filter" in page and "events loaded" in page       # what the page draws from


def test_live_run_controlled_and_faulted_replays_exactly(tmp_path):
    """PAUSED=1 VIEW=1: the run waits; garbage, vanished and surplus clients change nothing;
    10 single steps and a step of 490 quanta take the world exactly to 2.5 s (driving); a motor stall
    injected there and switched off 0.4 s later is in faults.toml (from the first quantum boundary
    no process had reached, the controller being ahead), and a run without the page,
    given that file, makes byte-identical traces."""
    live = tmp_path / "live"
    p = sim("MISSION=wander", "ROOM=empty", "UNTIL=4", "VIEW=1", "PAUSED=1", f"OUT={live}")
    try:
        wait_for(live / "attach.json")
        attach = json.loads((live / "attach.json").read_text())
        view, ctl = attach["view"], attach["control"]
        assert view.startswith("http://127.0.0.1:") and ctl == view + "api/control"
        assert attach["sonar_line"].startswith("/dev/pts/") and attach["bus_monitor"].endswith("bus.sock")
        time.sleep(1.0)
        assert world_t(view) == 0.0                       # paused before the first quantum
        host, port = view[len("http://"):].rstrip("/").split(":")
        for junk in (b"\x00\xff garbage\r\n\r\n", b"GET /api/stream HTTP/1.1\r\nHost: x\r\n\r\n"):
            with socket.create_connection((host, int(port))) as s:   # sent, then vanished
                s.sendall(junk)
        streams = [urllib.request.urlopen(view + "api/stream", timeout=5) for _ in range(16)]
        with pytest.raises(urllib.error.HTTPError, match="503"):
            urllib.request.urlopen(view + "api/stream", timeout=5)
        for s in streams:
            s.close()
        assert post(ctl, b"not json")[0] == 400
        assert post(ctl, b'{"cmd": "step", "quanta": "many"}')[0] == 400
        assert post(ctl, b"x" * 10_000)[0] == 413
        for _ in range(10):
            assert post(ctl, b'{"cmd": "step"}') == (200, {"ok": True})
        assert post(ctl, b'{"cmd": "step", "quanta": 490}')[0] == 200
        deadline = time.monotonic() + 20
        while (t := world_t(view)) != 2.5:
            assert time.monotonic() < deadline, f"the world did not stop at 2.5 s (at {t} s)"
            time.sleep(0.1)
        assert post(ctl, json.dumps({"cmd": "fault", "wire": "motor-left", "kind": "stall"}).encode())[0] == 200
        assert post(ctl, b'{"cmd": "step", "quanta": 80}')[0] == 200
        while world_t(view) != 2.9:
            assert time.monotonic() < deadline
            time.sleep(0.1)
        assert post(ctl, b'{"cmd": "fault-off", "id": "live-1"}')[0] == 200
        assert subprocess.run([sys.executable, "-m", "wire.view", "control", str(live), "resume"],
                              cwd=ROOT, capture_output=True, timeout=30).returncode == 0
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert f"view: {view}" in out
    assert "/ 4 s virtual" in err and "writing the run's files" in err
    from wire.faults import load_faults
    (filed,) = load_faults(live / "faults.toml")      # after every process's quantum, + 0.5 ms
    assert filed.id == "live-1" and filed.start_ns >= 2_500_500_000 and filed.end_ns >= 2_900_500_000
    assert (filed.start_ns - 500_000) % 5_000_000 == 0 == (filed.end_ns - 500_000) % 5_000_000
    summary = json.loads((live / "summary.json").read_text())
    assert summary["faults"][0]["id"] == "live-1" and summary["faults"][0]["fired"]
    assert summary["view"]["pages_refused"] == 1 and summary["view"]["commands_refused"] == 3
    assert summary["view"]["commands"] == 15 and summary["view"]["tap_garbage"] == 0
    assert filed.start_ns / 1e9 <= summary["faults"][0]["first_t"] < filed.end_ns / 1e9
    again = tmp_path / "again"
    r = subprocess.run([sys.executable, "-m", "wire.sim", "MISSION=wander", "ROOM=empty", "UNTIL=4",
                        f"FAULTS={live / 'faults.toml'}", f"OUT={again}"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    for name in TRACES:
        assert (live / name).read_bytes() == (again / name).read_bytes(), name
    assert "view:" not in r.stdout and json.loads((again / "attach.json").read_text())["view"] is None


def test_console_shows_the_listings_printf_live_and_changes_no_trace(tmp_path):
    """CONSOLE=1: Follow_Light's printf lines on stdout, stamped with virtual time, while the run
    goes; the events are those of the same run in one process (which echoes nothing)."""
    from wire.inproc import run_inprocess
    r = subprocess.run([sys.executable, "-m", "wire.sim", "MISSION=light", "ROOM=light", "UNTIL=3",
                        "CONSOLE=1", f"OUT={tmp_path / 'c'}"], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "  [    2.010 s] num1 = " in r.stdout
    run_inprocess("light", "light", seed=1, until_s=3, out_dir=tmp_path / "one")
    events = [l for l in (tmp_path / "c" / "events.jsonl").read_text().splitlines() if '"process"' not in l]
    assert events == (tmp_path / "one" / "events.jsonl").read_text().splitlines()
    printed = [l for l in r.stdout.splitlines() if l.startswith("  [")]
    assert len(printed) == sum('"console"' in l for l in events) > 0


def test_world_control_gate_pauses_steps_paces_and_files_live_faults(tmp_path):
    """wire/control.py on its own: the gate holds while paused and lets steps through one
    quantum at a time; SPEED restarts the schedule where the run stands; a live fault's entry in
    faults.toml loads back (load_faults) to the very start and end the world used."""
    import os
    import threading
    from wire.config import RunConfig
    from wire.control import WorldControl
    from wire.faults import FaultSet, load_faults

    class Host:
        faults = FaultSet([], 1, lambda ev: None)

        def add_fault(self, f):
            self.faults.add(f)

    class Slot:
        waits: list = []

        def waiting(self, what):
            self.waits.append(what)

    r, w = os.pipe()
    ctl = WorldControl(r, RunConfig(paused=True), Host(), tmp_path, Slot())
    q = 5_000_000

    def gate_in_thread(t):
        th = threading.Thread(target=ctl.gate, args=(t,), daemon=True)
        th.start()
        th.join(0.6)
        return th

    held = gate_in_thread(0)
    assert held.is_alive() and ctl.state()["paused"]          # PAUSED=1: held before quantum 0
    os.write(w, b'{"cmd": "step", "quanta": 2}\n')
    held.join(2)
    assert not held.is_alive()                                # first stepped quantum
    ctl.gate(q)                                               # the second goes through at once
    held = gate_in_thread(2 * q)
    assert held.is_alive()                                    # paused again after two
    os.write(w, b'{"cmd": "fault", "wire": "motor-left", "kind": "stall"}\n'
                b'{"cmd": "speed", "speed": 2}\n{"cmd": "resume"}\n')
    held.join(2)
    assert not held.is_alive() and not ctl.state()["paused"]
    assert ctl.pacer.speed == 2.0 and ctl.pacer.anchor[0] == 2 * q
    assert Slot.waits.count("paused") == 2
    os.write(w, b'{"cmd": "fault-off", "id": "live-1"}\n')
    ctl.gate(42 * q)
    live = Host.faults.live["motor-left"][0].fault
    (filed,) = load_faults(tmp_path / "faults.toml")
    assert (filed.id, filed.wire, filed.kind) == ("live-1", "motor-left", "stall")
    assert filed.start_ns == live.start_ns == 2 * q + 500_000
    assert filed.end_ns == live.end_ns == 42 * q + 500_000
    os.close(w)


def test_any_json_command_is_accepted_or_refused_with_one_line():
    """Whatever JSON a page or script posts, check_command returns a command or raises
    ConfigError (HTTP 400 with its line), never anything else."""
    from hypothesis import given, settings, strategies as st
    scalars = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=12)
    values = st.recursive(scalars, lambda v: st.lists(v, max_size=3) | st.dictionaries(st.text(max_size=8), v, max_size=3),
                          max_leaves=8)
    keys = st.sampled_from(["cmd", "quanta", "speed", "wire", "kind", "rate", "id", "range_m", "start", "x"])
    cmds = st.sampled_from(["pause", "resume", "step", "speed", "fault", "fault-off", "nope"])
    commands = st.builds(lambda c, extra: {"cmd": c, **extra}, cmds, st.dictionaries(keys, values, max_size=4))

    @settings(max_examples=300, derandomize=True, deadline=None)
    @given(st.one_of(values, commands))
    def check(cmd):
        try:
            out = check_command(cmd)
        except ConfigError as exc:
            assert "\n" not in str(exc) and str(exc)
        else:
            assert isinstance(out, dict) and out["cmd"] in ("pause", "resume", "step", "speed", "fault", "fault-off")
    check()


def test_watchdog_does_not_count_a_paused_world_as_stuck(tmp_path):
    from wire import progress
    from wire.watchdog import Watchdog
    path = tmp_path / "progress"
    progress.create(path)
    world = progress.Progress(path, "world")
    now = [0.0]
    dog = Watchdog(path, 5.0, clock=lambda: now[0])
    world.at(5_000_000, "")
    assert dog.check({}) is None
    world.waiting("paused")
    for now[0] in (10.0, 100.0, 1000.0):
        assert dog.check({}) is None                 # held by run control, for as long as it likes
    world.waiting("boards' DONE")
    for now[0] in range(1001, 1006):                  # the launcher checks each second
        assert dog.check({}) is None
    now[0] = 1006.0                                   # 5 s since the slot last changed (1001)
    assert dog.check({}).startswith("watchdog: no process advanced for 5 s")


def test_a_flood_of_idle_connections_costs_the_server_no_descriptor_and_then_clears(monkeypatch):
    """The live server runs in the launcher: 1000 connections that never finish a request once
    took every descriptor it had (29 000 tracebacks, and a launcher that could open no file).
    One over MAX_CONNECTIONS is closed at once; an idle one after REQUEST_TIMEOUT_S."""
    import os
    import wire.view as view
    counts, n = {}, 200
    server = Server(make_app({"mode": "replay"}), counts=counts).start()
    host, port = server.url.split("//")[1].strip("/").split(":")

    def idle(k: int) -> list[socket.socket]:
        socks = []
        for _ in range(k):
            s = socket.create_connection((host, int(port)), timeout=5)
            s.sendall(b"GET /api/run HTTP/1.1\r\nHost: x\r\n")        # never ends its headers
            socks.append(s)
        return socks
    held = []
    try:
        fds0 = len(os.listdir("/proc/self/fd"))
        held = idle(n)
        deadline = time.monotonic() + 10.0
        while counts.get("connections_refused", 0) < n - view.MAX_CONNECTIONS and time.monotonic() < deadline:
            time.sleep(0.05)
        server_side = len(os.listdir("/proc/self/fd")) - fds0 - len(held)
        assert server_side <= view.MAX_CONNECTIONS + 4, server_side
        assert counts["connections_refused"] == n - view.MAX_CONNECTIONS
        for s in held:
            s.close()
        monkeypatch.setattr(view, "REQUEST_TIMEOUT_S", 0.5)
        held = idle(3)
        time.sleep(1.5)
        assert counts.get("connections_timed_out") == 3
        with urllib.request.urlopen(server.url + "api/run", timeout=5) as r:
            assert json.loads(r.read()) == {"mode": "replay"}
    finally:
        for s in held:
            s.close()
        server.stop()


def test_a_replay_skips_event_lines_that_are_not_events(tmp_path):
    """A non-UTF-8 line in events.jsonl once ended `python -m wire.view RUN` with a traceback."""
    from wire.inproc import run_inprocess
    out = tmp_path / "run"
    run_inprocess("wander", "empty", seed=1, until_s=2, out_dir=out)
    good = (out / "events.jsonl").read_bytes().splitlines()
    (out / "events.jsonl").write_bytes(b"\n".join([good[0], b"\xff\xfe garbage", b"[1, 2]", *good[1:], b'{"t": 1']))
    assert replay_payload(out)["events"] == [json.loads(line) for line in good]
