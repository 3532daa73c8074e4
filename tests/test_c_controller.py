"""The thesis's program in C (controller/c/thesis) against the Python rendering (controller/):
the same seed gives the same ISA bus cycles, and the map mission the same landmarks and map.

Each mission runs twice through `python -m wire.sim` (five processes, as `make sim`), once with
CONTROLLER=python and once with CONTROLLER=c, and the two bus.asc files are compared cycle by
cycle: (virtual time, address, direction, value). The issue asks for the (address, value)
sequence over the first 10 virtual seconds; the times are compared too, because the two
programs are meant to be the same program to the microsecond (1 us per I/O cycle, the same
delays in the same order). A divergence is shown with its neighbourhood, so a failure says
where the programs part.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ROOM = "thesis-fig81"
SEED = 1
FIRST_S = 10.0
MAP_TOLERANCE_IN = 2

if shutil.which("gcc") is None or shutil.which("make") is None:
    if os.environ.get("CI"):
        raise RuntimeError("tests/test_c_controller.py needs gcc and make: apt-get install gcc make")
    pytest.skip("gcc/make missing: apt-get install gcc make", allow_module_level=True)


def start_sim(out: Path, controller: str, **variables) -> subprocess.Popen:
    args = [f"{k}={v}" for k, v in {"ROOM": ROOM, "SEED": SEED, **variables}.items()]
    args += [f"CONTROLLER={controller}", f"OUT={out}", "OVERWRITE=1"]
    return subprocess.Popen([sys.executable, "-m", "wire.sim", *args], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def finish(p: subprocess.Popen, out: Path) -> dict:
    stdout, stderr = p.communicate(timeout=300)
    assert p.returncode in (0, 1), f"{p.args}: exit {p.returncode}\n{stdout}\n{stderr}"
    return json.loads((out / "summary.json").read_text())


def bus_cycles(path: Path, until_s: float | None = None) -> list[tuple[int, str, str, str]]:
    """bus.asc's cycles as (time in us, address, Tx/Rx, value), up to until_s."""
    cycles = []
    for line in path.read_text().splitlines():
        f = line.split()
        if len(f) != 7 or f[3] not in ("Tx", "Rx"):
            continue
        t_us = round(float(f[0]) * 1e6)
        if until_s is not None and t_us > until_s * 1e6:
            break
        cycles.append((t_us, f[2], f[3], f[6]))
    return cycles


def divergence(a: list, b: list) -> str | None:
    """None when a == b, else where they first differ, with two cycles either side."""
    n = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), None)
    if n is None:
        if len(a) == len(b):
            return None
        n = min(len(a), len(b))
    lo = max(0, n - 2)
    rows = [f"  cycle {i}: python {a[i] if i < len(a) else '-'}   c {b[i] if i < len(b) else '-'}"
            for i in range(lo, min(n + 3, max(len(a), len(b))))]
    return f"first divergence at cycle {n} of {len(a)} / {len(b)}:\n" + "\n".join(rows)


def busdiff(a: Path, b: Path, until_s: float | None = None) -> str:
    """`python -m wire.busdiff`'s account of where two traces part (for a failure's message)."""
    args = [sys.executable, "-m", "wire.busdiff", str(a), str(b)]
    args += ["--until", str(until_s)] if until_s else []
    return subprocess.run(args, cwd=ROOT, text=True, capture_output=True).stdout


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Python and C runs of cruise, wander and fuzzy (FIRST_S) and of the whole map mission, all
    at once (the C map run is the longest, ~45 s of wall time: the others fit beside it)."""
    base = tmp_path_factory.mktemp("c-vs-python")
    started = {}
    for mission, until in (("map", None), ("cruise", FIRST_S), ("wander", FIRST_S), ("fuzzy", FIRST_S)):
        limit = {"UNTIL": until} if until else {}
        room = {"ROOM": "obstacles"} if mission == "fuzzy" else {}
        for controller in ("c", "python"):
            d = base / f"{mission}-{controller}"
            started[mission, controller] = d, start_sim(d, controller, MISSION=mission, **limit, **room)
    return {key: (d, finish(p, d)) for key, (d, p) in started.items()}


@pytest.mark.parametrize("mission", ["cruise", "wander", "map", "fuzzy"])
def test_first_ten_seconds_of_bus_cycles_are_the_same(runs, mission):
    a, b = runs[mission, "python"][0] / "bus.asc", runs[mission, "c"][0] / "bus.asc"
    py, c = bus_cycles(a, FIRST_S), bus_cycles(b, FIRST_S)
    assert len(py) > 1_000                       # the motors were driven: the test can fail
    assert divergence(py, c) is None, divergence(py, c) + "\n" + busdiff(a, b, FIRST_S)
    assert [(a, v) for _, a, _, v in py] == [(a, v) for _, a, _, v in c]


def test_fuzzy_navigator_makes_the_same_decisions(runs):
    """Chapter 5's navigator (controller/c/thesis/fuzzy.c): decisions.jsonl line for line, i.e.
    every pass's readings, fuzzy set digests, three defuzzified angles and wheel velocities."""
    py = (runs["fuzzy", "python"][0] / "fuzzy" / "decisions.jsonl").read_text().splitlines()
    c = (runs["fuzzy", "c"][0] / "fuzzy" / "decisions.jsonl").read_text().splitlines()
    assert len(py) > 100
    assert divergence(py, c) is None, divergence(py, c)


def _landmarks(run_dir: Path) -> list[str]:
    events = [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]
    return [e["type"] for e in events if e.get("kind") == "landmark" and e.get("stage") == "detected"]


def test_map_mission_gives_the_same_landmarks_and_map(runs):
    (py_dir, py), (c_dir, c) = runs["map", "python"], runs["map", "c"]
    assert (py["outcome"], py["reason"]) == (c["outcome"], c["reason"]) == ("success", "map closed with 6 nodes")
    assert _landmarks(py_dir) == _landmarks(c_dir) != []
    assert len(py["map"]) == len(c["map"]) >= 4
    for a, b in zip(py["map"], c["map"]):
        assert (a["node"], a["type"], a["next"], a["previous"]) == (b["node"], b["type"], b["next"], b["previous"])
        assert abs(a["distance_to_next"] - b["distance_to_next"]) <= MAP_TOLERANCE_IN, (a, b)
        assert abs(a["distance_to_previous"] - b["distance_to_previous"]) <= MAP_TOLERANCE_IN, (a, b)
    assert (c_dir / "nodes.txt").read_text() == (py_dir / "nodes.txt").read_text()
    assert (c_dir / "location.map").read_bytes() == (py_dir / "location.map").read_bytes()


def test_whole_map_mission_bus_trace_is_the_same(runs):
    """Stronger than the issue asks: every cycle of the whole map mission (~900 000)."""
    a, b = runs["map", "python"][0] / "bus.asc", runs["map", "c"][0] / "bus.asc"
    py, c = bus_cycles(a), bus_cycles(b)
    assert divergence(py, c) is None, divergence(py, c) + "\n" + busdiff(a, b)
