"""Golden digests: the traces of a few missions, byte for byte, as the reference models make them.

A change that moves one of these is deliberate: explain it in its commit and renew the digests
there (`python -m pytest tests/test_golden.py` prints the new ones on failure). The five
processes give the same bytes as one process (the lockstep order is the same), so the
multi-process case is held to the in-process goldens too (its events.jsonl adds only the
`process` exit events).
"""
from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest

from wire.inproc import run_inprocess

ROOT = Path(__file__).resolve().parents[1]
FILES = ("bus.asc", "serial.log", "events.jsonl", "sonar.csv", "trajectory.csv")

CASES = {
    "map-fig81-s1": dict(mission="map", room="thesis-fig81", seed=1, until_s=40),
    "wander-obstacles-s2": dict(mission="wander", room="obstacles", seed=2, until_s=30),
    "fuzzy-obstacles-s1": dict(mission="fuzzy", room="obstacles", seed=1, until_s=25),
    "light-s1": dict(mission="light", room="light", seed=1, until_s=20),
}

GOLDEN = {
    "map-fig81-s1": {"bus.asc": "ecd3d310e4a38edc", "serial.log": "976ef476dfb326e5",
                     "events.jsonl": "ce75fe4a771debba", "sonar.csv": "9f82499c6b3f5228",
                     "trajectory.csv": "0d3fe456e6a98862"},
    "wander-obstacles-s2": {"bus.asc": "3d5eaa0d48686200", "serial.log": "fa21ebe1e09f53e3",
                            "events.jsonl": "9aface5340823d24", "sonar.csv": "9046d48f715432c4",
                            "trajectory.csv": "b8b25f91abb38cbb"},
    "fuzzy-obstacles-s1": {"bus.asc": "41a6dab3febf252e", "serial.log": "78bfc2a2c98aa4bb",
                           "events.jsonl": "4337488f0898c99b", "sonar.csv": "daa759a7cce39f3a",
                           "trajectory.csv": "13c298d98cb2c579"},
    "light-s1": {"bus.asc": "d00e3fe5b267d4f2", "serial.log": "3deb78ccb404ace0",
                 "events.jsonl": "7ecb205140ffe647", "sonar.csv": "cf8d1a1c26f98275",
                 "trajectory.csv": "024cac60124f55c0"},
}


def digest_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def digests(out: Path, drop_process_events: bool = False) -> dict[str, str]:
    got = {}
    for name in FILES:
        data = (out / name).read_bytes()
        if name == "events.jsonl" and drop_process_events:
            data = b"".join(line for line in data.splitlines(keepends=True)
                            if b'"kind":"process"' not in line)
        got[name] = digest_bytes(data)
    return got


@pytest.mark.parametrize("case", sorted(CASES))
def test_in_process_traces_match_the_goldens(case, tmp_path):
    run_inprocess(out_dir=tmp_path, **CASES[case])
    assert digests(tmp_path) == GOLDEN[case], f"new digests for {case}: {digests(tmp_path)}"


@pytest.mark.parametrize("case", ["map-fig81-s1", "light-s1"])
def test_five_processes_give_the_golden_bytes(case, tmp_path):
    """Also the lookahead's proof: the controller runs ahead of the world (map), and its
    light-board writes wait for the world's LDR volts of their own quantum (light)."""
    kw = CASES[case]
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "wire.sim", f"MISSION={kw['mission']}",
                        f"ROOM={kw['room']}", f"SEED={kw['seed']}", f"UNTIL={kw['until_s']}",
                        f"OUT={out}"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert digests(out, drop_process_events=True) == GOLDEN[case]


STUCK_ROOM = str(Path(__file__).with_name("step_room.toml"))


def test_a_stuck_run_ends_the_same_in_one_and_five_processes(tmp_path):
    """The world ends a map run when the robot is pressed against a wall (world/stuck.py). The
    controller has run ahead of the world by then (its sonar board stalls on the touching
    transducer, so it waits for nothing until a bus read): what it made after the world's last
    quantum is dropped, and the five processes leave the in-process run's bytes."""
    one = run_inprocess("map", STUCK_ROOM, seed=1, until_s=120, out_dir=tmp_path / "one")
    assert one["outcome"] == "failure" and one["reason"].startswith("stuck: pressed against wall[0]")
    stuck = [e for e in one["events"] if e["kind"] == "stuck"]
    assert len(stuck) == 1 and stuck[0]["what"] == "pushing"
    assert stuck[0]["behaviour"] == "convex_corner_or_door" and stuck[0]["source"] == "world"
    assert one["virtual_seconds"] < 60                       # not run on to UNTIL=120
    five = tmp_path / "five"
    r = subprocess.run([sys.executable, "-m", "wire.sim", "MISSION=map", f"ROOM={STUCK_ROOM}",
                        "SEED=1", "UNTIL=120", f"OUT={five}"], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 1, r.stderr
    import json
    summary = json.loads((five / "summary.json").read_text())
    assert (summary["outcome"], summary["reason"]) == (one["outcome"], one["reason"])
    assert all(p["exit_code"] == 0 for p in summary["processes"])
    assert summary["virtual_seconds"] == one["virtual_seconds"]
    assert digests(five, drop_process_events=True) == digests(tmp_path / "one")
