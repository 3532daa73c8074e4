"""`python -m wire.summary OUT`: the summary of a run whose launcher was killed with `kill -9`,
made from the parts its processes left (they end on PR_SET_PDEATHSIG and write them)."""
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wire import progress
from wire.config import RunConfig
from wire.rundir import live_pids

ROOT = Path(__file__).resolve().parents[1]
NAMES = ["world", "sonar-board", "locomotion-board", "light-board", "controller"]


def summary_cli(out, *args, timeout=120):
    return subprocess.run([sys.executable, "-m", "wire.summary", str(out), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def one_line_exit_2(r) -> str:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    return lines[0]


def wait_until(cond, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


@pytest.fixture(scope="module")
def killed_launcher(tmp_path_factory):
    """A wander run whose launcher got SIGKILL a few seconds in; the children left to end."""
    out = tmp_path_factory.mktemp("killed") / "run"
    p = subprocess.Popen([sys.executable, "-m", "wire.sim", "MISSION=wander", "ROOM=empty", "UNTIL=600",
                          "SEED=3", "VCD=1", f"OUT={out}"], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.DEVNULL, text=True)
    for line in p.stdout:                         # the processes are started once the monitor is printed
        if line.startswith("sonar monitor:"):
            break
    # and built once the world has stepped (on a loaded machine that can take a while)
    assert wait_until(lambda: progress.read(out / ".parts" / "progress")["world"]["beats"], 120)
    time.sleep(2)
    p.send_signal(signal.SIGKILL)
    p.wait()
    p.stdout.close()
    assert wait_until(lambda: not live_pids(out), 60), "the run's processes outlived the launcher"
    parts = {n: json.loads((out / ".parts" / f"{n}.stats.json").read_text())
             for n in NAMES if (out / ".parts" / f"{n}.stats.json").exists()}
    pins = sorted(p.name for p in (out / ".parts").glob("*.pins"))
    return out, parts, pins


def test_the_next_run_into_an_interrupted_run_says_how_to_finish_it(killed_launcher):
    out, _, _ = killed_launcher
    r = subprocess.run([sys.executable, "-m", "wire.sim", "MISSION=cruise", "ROOM=empty", "UNTIL=1",
                        f"OUT={out}"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    line = one_line_exit_2(r)
    assert "interrupted run" in line and f"python -m wire.summary {out}" in line
    assert (out / ".parts" / "config.json").exists() and not (out / "summary.json").exists()


def test_killed_launcher_parts_become_an_interrupted_summary(killed_launcher):
    out, parts, pins = killed_launcher
    assert not (out / "summary.json").exists()
    r = summary_cli(out)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is True and s["outcome"] == "failure"
    assert s["reason"].startswith("interrupted: the launcher died")
    for name in NAMES:                            # a process without a part is named, not dropped
        assert (name in parts) == ([p["part"] for p in s["processes"] if p["name"] == name] == ["written"])
        if name not in parts:
            assert name in s["reason"]
    assert "world" in parts and "sonar-board" in parts
    world, sonar = parts["world"], parts["sonar-board"]
    assert world["virtual_ns"] > 0 and s["virtual_seconds"] == round(world["virtual_ns"] / 1e9, 6)
    assert s["distance_travelled_m"] == world["distance_travelled_m"] > 0
    assert s["sonar"]["packets_sent"] == sonar["packets_sent"] > 0
    ctl = parts.get("controller", {})
    assert s["bus"]["reads"] == ctl.get("reads", 0) and s["bus"]["writes"] == ctl.get("writes", 0)
    assert s["sonar"]["packets_accepted"] == ctl.get("packets_accepted", 0)
    assert s["digests"]["events"] is not None and s["digests"]["serial"] is not None
    if len(pins) == 4:                            # VCD=1: the boards' pin logs merged as the launcher would
        assert (out / "wires.vcd").read_bytes().startswith(b"$date")
        assert s["digests"]["wires"] is not None
    else:
        assert s["digests"]["wires"] is None
    assert not (out / ".parts").exists()


def test_a_summarised_run_is_left_alone(killed_launcher, tmp_path):
    out, _, _ = killed_launcher
    if not (out / "summary.json").exists():
        assert summary_cli(out).returncode == 0
    before = (out / "summary.json").read_bytes()
    r = summary_cli(out)
    assert r.returncode == 0 and "nothing to do" in r.stdout
    assert (out / "summary.json").read_bytes() == before


# ------------------------------------------------------------------------------ made-up parts
def fake_run(out: Path) -> Path:
    parts = out / ".parts"
    parts.mkdir(parents=True)
    cfg = RunConfig(mission="wander", room="empty", seed=7, until_s=30.0, out_dir=str(out))
    (parts / "config.json").write_text(json.dumps({"run": cfg.to_dict(), "out_dir": str(out),
                                                   "room_path": "empty"}))
    (parts / "world.stats.json").write_text(json.dumps(
        {"virtual_ns": 2_500_000_000, "stop": "lost", "collisions": 1, "distance_travelled_m": 0.75}))
    (parts / "controller.stats.json").write_text(json.dumps(
        {"reads": 40, "writes": 25, "packets_accepted": 3, "packets_rejected": 1}))
    (parts / "controller.events.jsonl").write_text(
        json.dumps({"t": 0.5, "kind": "protocol", "chip": "uart"}) + "\n"
        + json.dumps({"t": 1.0, "kind": "protocol", "chip": "uart"}) + "\n" + '{"t": 1.5, "ki')
    (parts / "sonar-board.stats.json").write_text('{"packets_sent": 1')      # cut by a kill
    return out


def test_counts_of_every_part_kept_and_every_missing_part_named(tmp_path):
    out = fake_run(tmp_path / "run")
    r = summary_cli(out, "--wait", "0")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["virtual_seconds"] == 2.5 and s["collisions"] == 1 and s["distance_travelled_m"] == 0.75
    assert s["bus"] | {"writes_by_address": {}} == {"cycles": 65, "reads": 40, "writes": 25,
                                                     "protocol_events": 2, "writes_by_address": {},
                                                     "monitor": None}
    assert s["sonar"]["packets_accepted"] == 3 and s["sonar"]["packets_rejected"] == 1
    assert s["sonar"]["packets_sent"] == 0                                   # its part is unreadable
    assert s["reason"] == ("interrupted: the launcher died before writing the summary (made from the "
                           "parts by wire.summary); no usable part from sonar-board (unreadable), "
                           "locomotion-board (missing), light-board (missing): its counts are 0")
    events = [json.loads(l) for l in (out / "events.jsonl").read_text().splitlines()]
    assert [e["kind"] for e in events] == ["protocol", "protocol", "interrupted"]
    assert s["seed"] == 7 and s["mission"] == "wander" and s["room"] == "empty"


def test_the_launcher_keeps_what_a_part_cut_short_by_a_kill_holds(tmp_path):
    """A process killed while it wrote its part: the launcher once died of the truncated JSON line
    (a traceback and no summary); it reads the parts as wire.summary does."""
    from wire.sim import Launcher
    from world.room import load_room
    out = fake_run(tmp_path / "run")
    launcher = Launcher(RunConfig(mission="wander", room="empty"), load_room("empty"), out)
    stats, events = launcher.collect()
    assert stats["controller"]["writes"] == 25 and stats["sonar-board"] == {} and stats["light-board"] == {}
    assert [e["t"] for e in events["controller"]] == [0.5, 1.0]          # the lines before the cut


def test_a_run_still_going_is_not_summarised(tmp_path):
    out = fake_run(tmp_path / "run")
    config = str((out / ".parts" / "config.json").resolve())
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", "--config", config])
    try:
        assert wait_until(lambda: live_pids(out) == [holder.pid], 10)
        line = one_line_exit_2(summary_cli(out, "--wait", "0.5"))
        assert "still going" in line and str(holder.pid) in line
        assert not (out / "summary.json").exists()
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.parametrize("make", ["empty-dir", "file", "missing", "bad-config"])
def test_not_a_run_is_one_line_and_exit_2(tmp_path, make):
    out = tmp_path / "x"
    if make == "empty-dir":
        out.mkdir()
    elif make == "file":
        out.write_text("hello\n")
    elif make == "bad-config":
        (out / ".parts").mkdir(parents=True)
        (out / ".parts" / "config.json").write_text("{not json")
    line = one_line_exit_2(summary_cli(out))
    assert line.startswith("summary: ") and str(out) in line
    if out.is_dir():
        assert not (out / "summary.json").exists()
