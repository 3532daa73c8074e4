"""Every exit path keeps the run's record: each signal to each process, a stopped process, a
second reader on the sonar line; and SPEED holds real time. Five real processes each time
(README, *Reliability*)."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.test_sim import ROOT, alive, assert_nothing_left, printed_path, start_sim, summary
from wire.proc import EXIT_PEER_LOST, signal_name

NAMES = ("world", "sonar-board", "locomotion-board", "light-board", "controller")


def pid_of(out: Path, name: str, timeout: float = 30) -> int:
    deadline = time.time() + timeout
    while time.time() < deadline:
        found = subprocess.run(["pgrep", "-f", f"wire.proc {name} --config {out}"],
                               capture_output=True, text=True).stdout.split()
        if found:
            return int(found[0])
        time.sleep(0.05)
    raise AssertionError(f"{name} never started")


def wait_virtual(out: Path, at_least_s: float, timeout: float = 60) -> None:
    """Until the world's progress slot shows the run under way."""
    from wire import progress
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            if progress.read(out / ".parts" / "progress")["world"]["t"] >= at_least_s:
                return
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.05)
    raise AssertionError("the run never got going")


def interrupted_run(out: Path, act, *args: str) -> subprocess.Popen:
    """A wander run that `act(p)` interrupts once it is under way (past the listing's 2 s wait,
    so the bus is busy); returns the ended launcher."""
    p = start_sim("MISSION=wander", "ROOM=empty", "UNTIL=600", f"OUT={out}", *args)
    try:
        act(p)
        p.communicate(timeout=90)
    finally:
        if p.poll() is None:
            p.kill()
    return p


def events(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL, signal.SIGHUP])
def test_a_signal_to_any_process_ends_the_run_with_its_record(name, sig, tmp_path):
    signalled_process_keeps_the_record(name, sig, tmp_path)


# signals whose default action ends a process silently: SIGIO, SIGPWR, SIGXCPU, the real-time
# ones once cost the controller its bus counts and sonar.csv
@pytest.mark.parametrize("name,sig", [("controller", signal.SIGIO), ("controller", signal.SIGRTMIN + 2),
                                      ("sonar-board", signal.SIGPWR), ("world", signal.SIGXCPU)])
def test_every_signal_a_process_can_catch_keeps_its_record(name, sig, tmp_path):
    signalled_process_keeps_the_record(name, sig, tmp_path)


def signalled_process_keeps_the_record(name, sig, tmp_path):
    out = tmp_path / "run"
    def kill(_):
        pid = pid_of(out, name)
        wait_virtual(out, 3.0)
        os.kill(pid, sig)
    p = interrupted_run(out, kill)
    assert p.returncode == 1
    s = summary(out)
    assert s["outcome"] == "failure" and name in s["reason"], s["reason"]
    assert s["virtual_seconds"] >= 3.0                # how far the run got, even with the world gone
    if name != "controller" or sig != signal.SIGKILL:
        assert s["bus"]["writes"] > 0                 # the controller's counts survive
        assert (out / "sonar.csv").exists() and (out / "bus.asc").stat().st_size > 0
    if name != "world" or sig != signal.SIGKILL:
        assert s["distance_travelled_m"] >= 0 and (out / "trajectory.csv").exists()
    exits = {e["name"]: e["exit_code"] for e in events(out) if e["kind"] == "process"}
    # SIGTERM, SIGHUP, ... are caught (the process writes its files, then exits 128 + n);
    # SIGKILL cannot be
    assert exits[name] == (-sig if sig == signal.SIGKILL else 128 + sig)
    assert_nothing_left(s, out)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGRTMIN + 1])
def test_a_signal_to_the_launcher_ends_every_process_with_the_record(sig, tmp_path):
    out = tmp_path / "run"
    p = interrupted_run(out, lambda p: (wait_virtual(out, 3.0), p.send_signal(sig)))
    assert p.returncode == 1
    s = summary(out)
    assert s["outcome"] == "failure" and f"interrupted by {signal_name(sig)}" == s["reason"], s["reason"]
    assert s["virtual_seconds"] >= 3.0 and s["bus"]["writes"] > 0
    assert (out / "sonar.csv").exists() and (out / "trajectory.csv").exists()
    assert_nothing_left(s, out)


def test_a_reader_that_closes_the_output_costs_the_run_nothing(tmp_path):
    """`make sim | head -1`: the launcher and the processes write on into a closed pipe (the
    launcher once died of EPIPE at its second line, leaving no summary)."""
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "wire.sim", "MISSION=wander", "ROOM=empty", "UNTIL=600",
                          f"OUT={out}"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        assert p.stdout.readline().startswith(b"run directory:")
        p.stdout.close()                                  # as head -1 does
        wait_virtual(out, 3.0)
        os.kill(pid_of(out, "light-board"), signal.SIGTERM)   # its neighbours print to the pipe
        p.wait(timeout=90)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1
    s = summary(out)
    assert s["reason"] == f"light-board process died (exit status {128 + signal.SIGTERM})", s["reason"]
    exits = {e["name"]: e["exit_code"] for e in events(out) if e["kind"] == "process"}
    assert set(exits.values()) <= {0, EXIT_PEER_LOST, 128 + signal.SIGTERM}, exits
    assert s["bus"]["writes"] > 0 and (out / "sonar.csv").exists()
    assert_nothing_left(s, out)


def test_a_stopped_board_is_named_by_the_watchdog_and_the_run_ends(tmp_path):
    out = tmp_path / "run"
    p = start_sim("MISSION=wander", "ROOM=empty", "UNTIL=600", "WATCHDOG=3", f"OUT={out}")
    pid = None
    try:
        pid = pid_of(out, "sonar-board")
        wait_virtual(out, 1.0)
        os.kill(pid, signal.SIGSTOP)
        _, err = p.communicate(timeout=90)
    finally:
        if pid and alive(pid):
            os.kill(pid, signal.SIGCONT)
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1
    s = summary(out)
    assert s["outcome"] == "failure"
    assert re.search(r"watchdog: .*sonar-board stopped", s["reason"]), s["reason"]
    assert "world at" in s["reason"] and "waiting for" in s["reason"]
    assert "watchdog" in err
    assert_nothing_left(s, out)


def test_the_watchdog_blames_no_process_when_the_whole_run_was_stopped(tmp_path):
    """Ctrl-Z (or SIGSTOP to the group) then fg: the launcher was stopped too, so the wall time
    of the pause is nobody's fault; a board stopped alone is still found (test above)."""
    from wire import progress
    from wire.watchdog import Watchdog
    path = tmp_path / "progress"
    progress.create(path)
    world = progress.Progress(path, "world")
    now = [0.0]
    dog = Watchdog(path, 3.0, clock=lambda: now[0])
    world.at(5_000_000, "boards' DONE")
    assert dog.check({}) is None
    now[0] = 60.0                                    # every process, the launcher too, stopped
    assert dog.check({}) is None
    for now[0] in (61.0, 62.0):                     # resumed, and then really stuck
        assert dog.check({}) is None
    now[0] = 63.0
    assert dog.check({}).startswith("watchdog: no process advanced for 3 s")


def steal_a_line_byte(line: str, controller: int, tries: int = 100) -> bytes:
    """Read what the controller has not read yet: stopped, it cannot win the race for the bytes
    the board has written (it reads a quantum's bytes when it begins the next one)."""
    fd = os.open(line, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        for _ in range(tries):
            os.kill(controller, signal.SIGSTOP)
            try:
                time.sleep(0.05)
                return os.read(fd, 64)
            except BlockingIOError:
                pass
            finally:
                os.kill(controller, signal.SIGCONT)
            time.sleep(0.02)
    finally:
        os.close(fd)
    return b""


def test_a_second_reader_on_the_sonar_line_is_reported_and_the_run_goes_on(tmp_path):
    out = tmp_path / "run"
    # edge following: a mission that does not fail on a collision the lost packet may cause
    p = start_sim("MISSION=edge", "ROOM=thesis-fig81", "UNTIL=30", "SPEED=2", f"OUT={out}")
    try:
        line = printed_path(p, "sonar line")
        wait_virtual(out, 3.0)
        stolen = steal_a_line_byte(line, pid_of(out, "controller"))
        p.communicate(timeout=180)
    finally:
        if p.poll() is None:
            p.kill()
    assert stolen
    assert p.returncode == 0, (summary(out)["outcome"], summary(out)["reason"])
    s = summary(out)
    assert s["virtual_seconds"] == 30.0
    lost = [e for e in events(out) if e.get("what") == "line-bytes-lost"]
    assert lost and sum(e["expected"] - e["read"] for e in lost) == len(stolen)
    accepted_after = [row for row in (out / "sonar.csv").read_text().splitlines()[1:]
                      if float(row.split(",")[0]) > lost[0]["t"] + 1.0]
    assert accepted_after                             # later packets still parse


def test_a_second_tool_that_changes_the_line_settings_is_undone_and_the_run_keeps_pace(tmp_path):
    """`stty -F <line> sane` (what a terminal program does on opening the line) once turned on
    line editing on the pty everyone shares: the controller then waited 5 s for each packet and
    a 60 s run would have taken hours. The controller puts raw mode back and says so."""
    out = tmp_path / "run"
    p = start_sim("MISSION=wander", "ROOM=empty", "UNTIL=60", f"OUT={out}")
    try:
        line = printed_path(p, "sonar line")
        wait_virtual(out, 3.0)
        subprocess.run(["stty", "-F", line, "sane"], check=True, timeout=10)
        p.communicate(timeout=90)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, (summary(out)["outcome"], summary(out)["reason"])
    assert summary(out)["virtual_seconds"] == 60.0
    changed = [e for e in events(out) if e.get("what") == "line-settings-changed"]
    assert len(changed) == 1 and changed[0]["wire"] == "sonar-serial"
    accepted_after = [row for row in (out / "sonar.csv").read_text().splitlines()[1:]
                      if float(row.split(",")[0]) > changed[0]["t"] + 1.0]
    assert len(accepted_after) > 50                   # packets parse on: ~2.3 a second


def test_speed_1_holds_real_time_within_one_per_cent(tmp_path):
    """SPEED paces on an absolute schedule (a late quantum is caught up, never carried as drift):
    ten virtual seconds take ten wall seconds from the first quantum to the last."""
    from tests.test_sim import sim
    r = sim("MISSION=wander", "ROOM=empty", "UNTIL=10", "SPEED=1", "TRACE=0", f"OUT={tmp_path / 'run'}")
    assert r.returncode == 0, r.stderr
    s = summary(tmp_path / "run")
    assert s["virtual_seconds"] == 10.0
    assert abs(s["quanta_rtf"] - 1.0) <= 0.01, s["quanta_wall_seconds"]
