"""AFFINITY: the world and the locomotion board share one CPU, the other processes the rest."""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wire.affinity import children, plan
from wire.config import ConfigError, from_variables

ROOT = Path(__file__).resolve().parents[1]


def test_the_pair_shares_one_cpu_and_the_rest_get_the_others():
    p = plan("auto", {0, 1, 2, 3}, salt=6)
    assert p["world"] == p["locomotion-board"] == {2}
    for name in ("controller", "sonar-board", "light-board"):
        assert p[name] == {0, 1, 3}


def test_the_pairs_cpu_turns_with_the_salt_so_side_by_side_runs_spread():
    assert {min(plan("auto", {4, 5}, salt)["world"]) for salt in range(4)} == {4, 5}


def test_nothing_is_placed_on_one_cpu_or_when_off():
    assert plan("auto", {3}, salt=1) == {}
    assert plan("off", {0, 1}, salt=1) == {}


def test_a_bad_value_is_refused_naming_the_choices():
    with pytest.raises(ConfigError, match=r"AFFINITY='fast': must be auto or off"):
        from_variables({"AFFINITY": "fast"})


def _processes_of(out: Path) -> dict[str, int]:
    found = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"wire.proc" in cmd and str(out).encode() in b" ".join(cmd):
            found[cmd[cmd.index(b"wire.proc") + 1].decode()] = int(pid)
    return found


def _watch(out: Path, *variables: str) -> tuple[dict, dict]:
    """Run a cruise into `out`, sampling every process's CPUs (and the controller's children's)
    until it ends; the last placement seen of each (they are placed once built)."""
    p = subprocess.Popen([sys.executable, "-m", "wire.sim", "MISSION=cruise", "ROOM=empty", "UNTIL=8",
                          "SPEED=2", f"OUT={out}", *variables], cwd=ROOT, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    seen, program = {}, {}
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None:
        for name, pid in _processes_of(out).items():
            try:
                seen[name] = os.sched_getaffinity(pid)
                if name == "controller":
                    for child in children(pid):
                        program[child] = os.sched_getaffinity(child)
            except OSError:
                pass
        time.sleep(0.1)
    assert p.wait(timeout=120) == 0, p.stderr.read()
    return seen, program


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="placement needs two CPUs")
def test_a_run_places_its_processes_and_says_so_in_the_summary(tmp_path):
    out = tmp_path / "run"
    seen, _ = _watch(out)
    assert len(seen) == 5, seen
    assert seen["world"] == seen["locomotion-board"] and len(seen["world"]) == 1
    assert not seen["world"] & seen["controller"]
    placed = json.loads((out / "summary.json").read_text())["cpu_placement"]
    assert placed["world"] == sorted(seen["world"]) and placed["controller"] == sorted(seen["controller"])


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="placement needs two CPUs")
def test_a_c_controller_program_runs_on_the_controllers_cpus(tmp_path):
    seen, program = _watch(tmp_path / "run", "CONTROLLER=c", "PROGRAM=controller/c/examples/cruise.c")
    assert program and all(cpus == seen["controller"] for cpus in program.values()), (seen, program)
