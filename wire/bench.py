"""`make bench`: measures (never asserts) speed and memory, in one sitting.

* a calibration loop (fixed pure-Python work): the host's own speed varies up to 3x between days,
  so compare figures only beside the same calibration time;
* whole runs with five processes, `wander` (empty) and `map` (thesis-fig81), 60 virtual s at
  SPEED=0, tracing full (bus, serial and wires.vcd), on (the default), off, and on with VIEW=1
  (the taps and the page's server, no browser: the view's cost): wall s from
  command to exit, real-time factor, CPU ms per virtual second and peak RSS of each process,
  bus cycles per wall second, sonar bytes; the map run at trace off once more with AFFINITY=off
  (the kernel placing the processes), beside the default placement (wire/affinity.py);
* `map` again with SONAR=firmware (the sonar board on the 8051 core), and with CONTROLLER=c (the thesis's program in C on the runtime, when gcc is there):
  the controller's CPU per virtual second, the C program's included (its process is the
  controller process's child, waited for);
* the same missions in one process (wire/inproc.py), tracing off;
* start-up: a run of one quantum, command to its first quantum and command to exit;
* ISA cycles to a locomotion-board process: posted writes per second, read round trip;
* the acoustics cost per ping in rooms of 4, 40 and 400 wall faces (wire/bench_acoustics.py);
* what the walls cost a whole run: CPU ms per virtual second of `wander` in one process in the
  generated halls of 4 and of 400 faces (the same generator), alternated, min of two each;
* the sonar board on the 8051 core (SONAR=firmware) alone: its real-time factor;
* campaign throughput: runs per hour of a campaign of short five-process runs (wander, empty,
  10 virtual s) on a Dask LocalCluster of 1 and of 2 workers (cluster start-up apart).
Prints a table and writes bench.json.
"""
from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from wire.channel import Channel
from wire.config import RunConfig

RUNS = [("wander", "empty", 60), ("map", "thesis-fig81", 60)]
TRACES = {"full": ("TRACE=1", "VCD=1"),      # bus.asc, serial.log and wires.vcd
          "on": ("TRACE=1", "VCD=0"),        # the default: bus.asc and serial.log
          "off": ("TRACE=0", "VCD=0"),
          "view": ("TRACE=1", "VCD=0", "VIEW=1")}   # "on" with the live page served (no browser)
ACOUSTICS_WALLS = (4, 40, 400)


def calibration() -> dict:
    """A fixed loop of interpreter work (min of 5): the yardstick for this sitting."""
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        acc = 0
        for i in range(1_000_000):
            acc += i * i % 7
        best = min(best, time.perf_counter() - t0)
    return {"loop_1e6_ms": round(best * 1000, 1)}


def run_sim(mission: str, room: str, until: float, trace: str, affinity: str = "auto",
            controller: str = "python", sonar: str = "model") -> dict:
    with tempfile.TemporaryDirectory(prefix=f"bench-{mission}-") as tmp:     # nothing left in /tmp
        return _run_sim_in(Path(tmp) / "run", mission, room, until, trace, affinity, controller, sonar)


def _run_sim_in(out: Path, mission: str, room: str, until: float, trace: str, affinity: str = "auto",
                controller: str = "python", sonar: str = "model") -> dict:
    cmd = [sys.executable, "-m", "wire.sim", f"MISSION={mission}", f"ROOM={room}", f"UNTIL={until}",
           "SEED=1", f"OUT={out}", f"AFFINITY={affinity}", *TRACES[trace], f"CONTROLLER={controller}",
           f"SONAR={sonar}"]
    t0 = time.perf_counter()
    subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0                 # command to exit, start-up included
    s = json.loads((out / "summary.json").read_text())
    vs = s["virtual_seconds"]
    return {"mission": mission, "controller": controller, "sonar": sonar, "trace": trace, "affinity": affinity,
            "virtual_s": vs, "wall_s": round(wall, 2),
            "start_up_s": s.get("start_up_seconds"), "quanta_rtf": s.get("quanta_rtf"),
            "rtf": round(vs / wall, 1), "run_wall_s": s["wall_seconds"],
            "bus_cycles_per_wall_s": round(s["bus"]["cycles"] / wall), "sonar_bytes": s["sonar"]["bytes"],
            "outcome": s["outcome"],
            "cpu_ms_per_vs": {p["name"]: round(1000 * (p.get("cpu_seconds") or 0) / vs, 1)
                              for p in s["processes"]},
            "peak_rss_kb": {p["name"]: p.get("peak_rss_kb") for p in s["processes"]}}


def in_process(mission: str, room: str, until: float) -> dict:
    from wire.inproc import run_inprocess
    t0 = time.perf_counter()
    s = run_inprocess(mission, room, seed=1, until_s=until)
    wall = time.perf_counter() - t0
    return {"mission": mission, "virtual_s": s["virtual_seconds"], "wall_s": round(wall, 2),
            "rtf": round(s["virtual_seconds"] / wall, 1)}


def start_up() -> dict:
    """One quantum of wander, tracing off: what a run costs before and after its work."""
    runs = [run_sim("wander", "empty", 0.005, "off") for _ in range(3)]
    return {"one_quantum_run_wall_s": min(r["wall_s"] for r in runs),
            "command_to_first_quantum_s": min(r["start_up_s"] for r in runs)}


def _board_server(fd: int, parent_fd: int) -> None:
    from wire.channel import ChannelClosed
    from wire.hosts.board import serve_bus_quantum
    from wire.hosts.locomotion import LocomotionHost
    os.close(parent_fd)                 # the forked copy of the parent's end would keep us alive
    host = LocomotionHost(RunConfig())
    ch = Channel.from_fd(fd)
    try:
        while True:
            serve_bus_quantum(host, ch)
    except ChannelClosed:
        pass


def isa_cycles(reads: int = 5000, quanta: int = 400) -> dict:
    """Reads: the round trip of one `inportb`. Writes: `Write_To_Register`'s 7-cycle sequence
    posted 100 times per quantum (the map mission's rate is ~20), each quantum ended and
    waited for, so the board's own work per write is in the figure."""
    from wire.busmaster import RemoteBoard
    a, b = Channel.pair("bench")
    proc = multiprocessing.get_context("fork").Process(target=_board_server, args=(b.fileno(), a.fileno()),
                                                       daemon=True)
    proc.start()
    b.close()
    board = RemoteBoard(a)
    samples = []
    for i in range(reads):
        t0 = time.perf_counter_ns()
        board.cycle_read(0x30A, 1000 * i)
        samples.append(time.perf_counter_ns() - t0)
    sequence = [(0x303, 0x80), (0x300, 0xFD), (0x302, 0x20), (0x300, 0xFF), (0x302, 0x55),
                (0x300, 0xF7), (0x300, 0xFF)]           # R20H <- 55H on the left chip, as listed
    t, writes = 1000 * reads + 1_000_000, 0
    t0 = time.perf_counter()
    for q in range(quanta):
        for _ in range(100):
            for address, value in sequence:
                board.cycle_write(address, value, t)
                t += 1000
                writes += 1
        board.cycle_read(0x30A, t)                        # waits for the board to apply them
        t += 1000
    write_s = time.perf_counter() - t0
    a.close()
    proc.join(5)
    if proc.is_alive():
        proc.terminate()
    samples.sort()
    return {"reads": reads, "read_median_us": round(statistics.median(samples) / 1000, 2),
            "read_p99_us": round(samples[int(0.99 * reads)] / 1000, 2),
            "writes": writes, "writes_per_s": round(writes / write_s),
            "write_us": round(1e6 * write_s / writes, 2)}


def sonar_firmware(virtual_s: float = 20.0) -> dict:
    """The sonar board on the AT89C55 core (SONAR=firmware) alone: the App. 3 image firing its
    nine transducers at echoes of 8-9 ms, bytes and pins dropped; real-time factor of the board
    after its first virtual second (which builds its tables and blocks, timed apart)."""
    from emulators.boards.sonar_firmware import SonarFirmwareBoard
    from wire.sched import MS, S, Scheduler
    sched, frames = Scheduler(), []
    board = SonarFirmwareBoard(sched, lambda ev: None,
                               ping=lambda idx: [[8 * MS + 123_457 * i] for i in idx],
                               tx=lambda t, byte, bit: frames.append(byte))
    board.start()
    wall0 = time.perf_counter()
    sched.run_until(S)               # the first virtual second builds the core's tables and blocks
    first_s = time.perf_counter() - wall0
    wall0, cpu0 = time.perf_counter(), time.process_time()
    sched.run_until(int((1 + virtual_s) * S))
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return {"virtual_s": virtual_s, "wall_s": round(wall, 2), "rtf": round(virtual_s / wall, 1),
            "cpu_rtf": round(virtual_s / cpu, 1), "first_second_wall_s": round(first_s, 3),
            "bytes": len(frames)}


def acoustics() -> list[dict]:
    from wire.bench_acoustics import acoustics_cost
    return [acoustics_cost(n) for n in ACOUSTICS_WALLS]


ROOM_COST_FACES = (4, 400)
ROOM_COST_S = 30.0


def room_cost() -> dict:
    """CPU ms per virtual second of a whole wander run (one process, no trace) in halls of 4 and
    of 400 faces: issue 11's "a 400-segment room costs at most 2x a 4-wall room"."""
    from wire.bench_acoustics import hall_toml
    from wire.inproc import run_inprocess
    best = {n: float("inf") for n in ROOM_COST_FACES}
    with tempfile.TemporaryDirectory(prefix="bench-rooms-") as tmp:
        for _ in range(2):
            for n in ROOM_COST_FACES:
                room = Path(tmp) / f"hall-{n}.toml"
                room.write_text(hall_toml(n))
                cpu0 = time.process_time()
                run_inprocess("wander", str(room), seed=1, until_s=ROOM_COST_S)
                best[n] = min(best[n], (time.process_time() - cpu0) / ROOM_COST_S * 1000)
    lo, hi = ROOM_COST_FACES
    return {"mission": "wander", "virtual_s": ROOM_COST_S,
            "cpu_ms_per_vs": {str(n): round(v, 1) for n, v in best.items()},
            "ratio": round(best[hi] / best[lo], 2)}


CAMPAIGN_RUNS = 6                  # wander in `empty`, 10 virtual s each, five processes
CAMPAIGN_UNTIL_S = 10.0


def campaign_throughput(workers: int, runs: int = CAMPAIGN_RUNS) -> dict:
    """Runs per hour of a small campaign on a LocalCluster of `workers` (wire.campaign)."""
    from wire.campaign import engine
    from wire.campaign.spec import build
    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
        doc = {"name": "bench", "vars": {"MISSION": "wander", "ROOM": "empty"},
               "limits": {"wander": CAMPAIGN_UNTIL_S}, "axes": {"SEED": list(range(1, runs + 1))}}
        campaign = build(doc, Path(tmp) / "bench.toml", str(Path(tmp) / "out"))
        t0 = time.perf_counter()
        client, cluster = engine.open_client(workers, None)
        start = time.perf_counter() - t0
        try:
            t0 = time.perf_counter()
            rows = engine.run(campaign, client=client, progress_stream=open(os.devnull, "w"))
            wall = time.perf_counter() - t0
        finally:
            client.close()
            cluster.close()
    return {"workers": workers, "runs": len(rows), "virtual_s_each": CAMPAIGN_UNTIL_S,
            "failed": sum(1 for r in rows if r.get("error")), "wall_s": round(wall, 2),
            "runs_per_hour": round(3600 * len(rows) / wall), "cluster_start_s": round(start, 2)}


def main() -> int:
    results = {"cpus": os.cpu_count(), "calibration": calibration(), "start_up": start_up(),
               "isa": isa_cycles(), "runs": [], "in_process": [], "acoustics": acoustics(),
               "room_cost": room_cost(), "sonar_firmware": sonar_firmware()}
    for mission, room, until in RUNS:
        for trace in TRACES:
            results["runs"].append(run_sim(mission, room, until, trace))
        results["in_process"].append(in_process(mission, room, until))
    # the same map run with the kernel placing the processes (wire/affinity.py): what AFFINITY buys
    results["runs"].append(run_sim("map", "thesis-fig81", 60, "off", affinity="off"))
    results["campaign_throughput"] = [campaign_throughput(w) for w in (1, 2)]
    if shutil.which("gcc"):
        results["runs"].append(run_sim("map", "thesis-fig81", 60, "on", controller="c"))
    results["runs"].append(run_sim("map", "thesis-fig81", 60, "on", sonar="firmware"))
    results["calibration_after"] = calibration()
    print_table(results)
    Path("bench.json").write_text(json.dumps(results, indent=2) + "\n")
    print("wrote bench.json")
    return 0


def print_table(r: dict) -> None:
    cal = r["calibration"]["loop_1e6_ms"], r["calibration_after"]["loop_1e6_ms"]
    print(f"calibration: 1e6-iteration loop {cal[0]} ms before, {cal[1]} ms after ({r['cpus']} CPUs)")
    print(f"{'mission':<8} {'trace':<5} {'AFFINITY':<8} {'virt s':>6} {'wall s':>7} {'rtf':>6} "
          f"{'quanta':>6} {'cycles/s':>9} {'sonar B':>7}  CPU ms/vs (world/sonar/loco/light/ctl)  peak RSS MB")
    for run in r["runs"]:
        cpu = "/".join(f"{v:g}" for v in run["cpu_ms_per_vs"].values())
        rss = "/".join(f"{(v or 0) / 1024:.0f}" for v in run["peak_rss_kb"].values())
        name = run["mission"] + ("/c" if run.get("controller") == "c" else "") + \
            ("/fw" if run.get("sonar") == "firmware" else "")
        print(f"{name:<8} {run['trace']:<5} {run['affinity']:<8} {run['virtual_s']:>6.0f} "
              f"{run['wall_s']:>7.2f} {run['rtf']:>6} {run['quanta_rtf'] or 0:>6.1f} "
              f"{run['bus_cycles_per_wall_s']:>9} {run['sonar_bytes']:>7}  {cpu:<38} {rss}")
    for run in r["in_process"]:
        print(f"in one process: {run['mission']} {run['virtual_s']:.0f} s in {run['wall_s']} s = {run['rtf']}x")
    print(f"start-up: command to the first quantum {r['start_up']['command_to_first_quantum_s']} s; "
          f"a one-quantum run takes {r['start_up']['one_quantum_run_wall_s']} s, command to exit")
    isa = r["isa"]
    print(f"ISA to a locomotion-board process: read round trip median {isa['read_median_us']} µs, "
          f"p99 {isa['read_p99_us']} µs; posted writes {isa['writes_per_s']}/s ({isa['write_us']} µs each)")
    for c in r.get("campaign_throughput", []):
        print(f"campaign throughput: {c['workers']} worker(s), {c['runs']} runs of {c['virtual_s_each']:g} "
              f"virtual s (five processes) in {c['wall_s']} s = {c['runs_per_hour']} runs/hour "
              f"(LocalCluster start {c['cluster_start_s']} s apart)")
    fw = r["sonar_firmware"]
    print(f"sonar board on the 8051 core alone: {fw['virtual_s']:g} virtual s in {fw['wall_s']} s = "
          f"{fw['rtf']}x real time ({fw['cpu_rtf']}x per CPU second, {fw['bytes']} bytes sent), "
          f"after a first virtual second of {fw['first_second_wall_s']} s (tables and blocks built)")
    for a in r["acoustics"]:
        print(f"acoustics: {a['walls']} walls {a.get('ms_per_ping')} ms per ping, "
              f"peak {a.get('peak_mb')} MB")
    rc = r["room_cost"]
    faces = " / ".join(f"{n} faces {v} ms" for n, v in rc["cpu_ms_per_vs"].items())
    print(f"room cost: {rc['mission']} in one process, CPU per virtual second: {faces} "
          f"(ratio {rc['ratio']})")


if __name__ == "__main__":
    sys.exit(main())
