"""End to end: `python -m wire.sim` with five real processes, real ptys and bus channels."""
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import serial

ROOT = Path(__file__).resolve().parents[1]


def sim(*args, timeout=300, **kw):
    return subprocess.run([sys.executable, "-m", "wire.sim", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, **kw)


def start_sim(*args):
    return subprocess.Popen([sys.executable, "-m", "wire.sim", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def printed_path(p: subprocess.Popen, label: str) -> str:
    """The path the launcher prints as `<label>: <path>` (sonar line, sonar monitor)."""
    while True:
        text = p.stdout.readline()
        assert text, p.stderr.read()
        m = re.match(rf"{label}: (\S+)", text)
        if m:
            return m.group(1)


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is not running; check /proc state
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


def assert_nothing_left(s: dict, out: Path):
    for p in s["processes"]:
        assert not alive(p["pid"]), f"{p['name']} still running"
    assert not (out / "bus.sock").exists()
    assert not (out / ".parts").exists()


@pytest.fixture(scope="module")
def wander_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("wander")
    r = sim("MISSION=wander", "ROOM=empty", "UNTIL=120", "SEED=1", f"OUT={out}")
    return r, out


def test_wander_runs_end_to_end_in_five_processes(wander_run):
    r, out = wander_run
    assert r.returncode == 0, r.stderr
    s = summary(out)
    assert s["outcome"] in ("success", "until")
    names = [p["name"] for p in s["processes"]]
    assert names == ["world", "sonar-board", "locomotion-board", "light-board", "controller"]
    assert len({p["pid"] for p in s["processes"]}) == 5
    assert all(p["exit_code"] == 0 for p in s["processes"])
    assert 250 <= s["sonar"]["packets_accepted"] <= 300
    for a in ("0x300", "0x301", "0x302", "0x303"):
        assert s["bus"]["writes_by_address"].get(a, 0) > 0
    assert s["collisions"] == 0
    assert s["distance_travelled_m"] > 5.0
    for f in ("summary.json", "events.jsonl", "serial.log", "bus.asc", "trajectory.png",
              "trajectory.csv", "sonar.csv"):
        assert (out / f).stat().st_size > 0, f
    assert_nothing_left(s, out)
    line = re.search(r"^sonar line: (/dev/pts/\d+)$", r.stdout, re.M)
    monitor = re.search(r"^sonar monitor: (/dev/pts/\d+)$", r.stdout, re.M)
    assert line and monitor
    assert not holders_of({line.group(1), monitor.group(1)}, out)


def holders_of(paths: set[str], out: Path) -> list[str]:
    """Processes of this run (its OUT on their command line) that still hold one of `paths` (a
    pty number freed by the run may already be another run's on a busy machine)."""
    held = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            if str(out).encode() not in (proc / "cmdline").read_bytes():
                continue
            for fd in (proc / "fd").iterdir():
                if os.readlink(fd) in paths:
                    held.append(proc.name)
        except OSError:
            continue
    return held


def test_in_process_and_multi_process_runs_give_the_same_traces(tmp_path):
    from wire.inproc import run_inprocess
    run_inprocess("wander", "empty", seed=3, until_s=15, out_dir=tmp_path / "inproc", vcd=True)
    assert sim("MISSION=wander", "ROOM=empty", "UNTIL=15", "SEED=3", "VCD=1",
               f"OUT={tmp_path / 'procs'}").returncode == 0
    for name in ("bus.asc", "serial.log", "trajectory.csv", "sonar.csv", "wires.vcd"):
        assert (tmp_path / "inproc" / name).read_bytes() == (tmp_path / "procs" / name).read_bytes(), name


def test_same_seed_same_digests_other_seed_other_path(wander_run, tmp_path):
    _, out1 = wander_run
    out2, out3 = tmp_path / "a", tmp_path / "b"
    assert sim("MISSION=wander", "ROOM=empty", "UNTIL=120", "SEED=1", f"OUT={out2}").returncode == 0
    assert summary(out1)["digests"] == summary(out2)["digests"]
    assert (out1 / "trajectory.csv").read_bytes() == (out2 / "trajectory.csv").read_bytes()
    assert sim("MISSION=wander", "ROOM=empty", "UNTIL=120", "SEED=2", f"OUT={out3}").returncode == 0
    assert (out1 / "trajectory.csv").read_bytes() != (out3 / "trajectory.csv").read_bytes()


def test_sonar_packets_cross_the_monitor_pty(tmp_path):
    p = start_sim("MISSION=wander", "ROOM=empty", "UNTIL=4", "SPEED=1", f"OUT={tmp_path}")
    try:
        monitor = printed_path(p, "sonar monitor")
        with serial.Serial(monitor, 2400, timeout=3) as port:
            data = port.read(120)
    finally:
        p.communicate(timeout=60)
    packets = re.findall(rb"S(\d{27})E", data)
    assert packets, data
    assert p.returncode == 0


def test_killing_a_board_fails_the_run_and_leaves_nothing(tmp_path):
    p = start_sim("MISSION=wander", "ROOM=empty", "UNTIL=600", f"OUT={tmp_path}")
    try:
        deadline = time.time() + 30
        pid = None
        while pid is None and time.time() < deadline:
            out = subprocess.run(["pgrep", "-f", f"wire.proc locomotion-board --config {tmp_path}"],
                                 capture_output=True, text=True).stdout.split()
            pid = int(out[0]) if out else None
            time.sleep(0.1)
        assert pid, "locomotion board never started"
        time.sleep(1.0)
        os.kill(pid, signal.SIGKILL)
        p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1
    s = summary(tmp_path)
    assert s["outcome"] == "failure" and "locomotion-board" in s["reason"]
    events = [json.loads(l) for l in (tmp_path / "events.jsonl").read_text().splitlines()]
    assert any(e["kind"] == "process" and e["name"] == "locomotion-board" and e["exit_code"] == -9
               for e in events)
    assert_nothing_left(s, tmp_path)


def test_ctrl_c_stops_every_process(tmp_path):
    p = start_sim("MISSION=wander", "ROOM=empty", "UNTIL=600", f"OUT={tmp_path}")
    time.sleep(3)
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=60)
    assert p.returncode == 1
    s = summary(tmp_path)
    assert s["outcome"] == "failure" and "SIGINT" in s["reason"]
    assert s["virtual_seconds"] > 0                        # how far the run got
    assert_nothing_left(s, tmp_path)


@pytest.mark.parametrize("args,words", [(["ROOM=nowhere"], "ROOM"), (["SEED=abc"], "SEED"),
                                        (["COLOUR=red"], "COLOUR"), (["MISSION=fly"], "MISSION"),
                                        (["MISSION=fuzzy", "ROOM=empty"], "TARGET")])
def test_bad_input_exits_2_with_one_line(args, words):
    r = sim(*args, timeout=60)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and words in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("args,words", [
    (["START=9,9,0"], "not on the floor"),                              # beyond thesis-fig81's walls
    (["ROOM=obstacles", "START=2.1,1.25,0"], "obstacle[0]"),            # on the cardboard box
    (["MISSION=navigate", "MAP={bad}"], "node count"),
    (["MISSION=navigate", "MAP={good}", "DEST=6"], "DEST=6"),           # six nodes: 0..5
])
def test_inputs_unusable_in_the_room_exit_2_before_anything_starts(tmp_path, args, words):
    from controller.mapfile import Node, location_map_bytes
    (tmp_path / "bad.map").write_bytes(b"garbage\n")
    (tmp_path / "good.map").write_bytes(location_map_bytes(6, [Node(0, 1, 50, 5, 45)] * 6))
    args = [a.format(bad=tmp_path / "bad.map", good=tmp_path / "good.map") for a in args]
    r = sim(*args, f"OUT={tmp_path / 'run'}", timeout=60)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and words in r.stderr, r.stderr
    assert not (tmp_path / "run").exists()                             # nothing started
