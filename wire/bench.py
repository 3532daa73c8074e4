"""`make bench`: measures (never asserts) speed and memory of whole runs and of one ISA read.

For `wander` and `map` at SPEED=0, tracing full (bus, serial and wires.vcd), on (the default: bus
and serial) and off: virtual s, wall s, real-time factor, bus cycles per wall second, sonar bytes,
peak RSS of each process; plus the round trip of one ISA read to a locomotion-board process
(median, p99). Prints a table and writes bench.json.
"""
from __future__ import annotations

import json
import multiprocessing
import os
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
          "off": ("TRACE=0", "VCD=0")}


def run_sim(mission: str, room: str, until: int, trace: str) -> dict:
    with tempfile.TemporaryDirectory(prefix=f"bench-{mission}-") as tmp:     # nothing left in /tmp
        return _run_sim_in(Path(tmp), mission, room, until, trace)


def _run_sim_in(out: Path, mission: str, room: str, until: int, trace: str) -> dict:
    cmd = [sys.executable, "-m", "wire.sim", f"MISSION={mission}", f"ROOM={room}", f"UNTIL={until}",
           "SEED=1", f"OUT={out}", *TRACES[trace]]
    subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    s = json.loads((out / "summary.json").read_text())
    return {"mission": mission, "trace": trace, "virtual_s": s["virtual_seconds"], "wall_s": s["wall_seconds"],
            "rtf": s["rtf"], "bus_cycles_per_wall_s": round(s["bus"]["cycles"] / s["wall_seconds"]),
            "sonar_bytes": s["sonar"]["bytes"], "outcome": s["outcome"],
            "peak_rss_kb": {p["name"]: p.get("peak_rss_kb") for p in s["processes"]}}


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


def isa_read_round_trip(n: int = 5000) -> dict:
    from wire.busmaster import RemoteBoard
    a, b = Channel.pair("bench")
    proc = multiprocessing.get_context("fork").Process(target=_board_server, args=(b.fileno(), a.fileno()),
                                                       daemon=True)
    proc.start()
    b.close()
    board = RemoteBoard(a)
    samples = []
    for i in range(n):
        t0 = time.perf_counter_ns()
        board.cycle_read(0x30A, 1000 * i)
        samples.append(time.perf_counter_ns() - t0)
    a.close()
    proc.join(5)
    if proc.is_alive():
        proc.terminate()
    samples.sort()
    return {"reads": n, "median_us": round(statistics.median(samples) / 1000, 2),
            "p99_us": round(samples[int(0.99 * n)] / 1000, 2)}


def main() -> int:
    results = {"runs": [], "isa_read": isa_read_round_trip(), "cpus": os.cpu_count()}
    for mission, room, until in RUNS:
        for trace in TRACES:
            results["runs"].append(run_sim(mission, room, until, trace))
    print(f"{'mission':<8} {'trace':<5} {'virtual s':>9} {'wall s':>7} {'rtf':>6} {'cycles/s':>9} "
          f"{'sonar B':>7}  peak RSS kB (world/sonar/loco/light/ctl)")
    for r in results["runs"]:
        rss = "/".join(str(v) for v in r["peak_rss_kb"].values())
        print(f"{r['mission']:<8} {r['trace']:<5} {r['virtual_s']:>9.1f} {r['wall_s']:>7.2f} "
              f"{r['rtf']:>6} {r['bus_cycles_per_wall_s']:>9} {r['sonar_bytes']:>7}  {rss}")
    isa = results["isa_read"]
    print(f"ISA read round trip to the locomotion-board process: median {isa['median_us']} µs, "
          f"p99 {isa['p99_us']} µs ({isa['reads']} reads)")
    Path("bench.json").write_text(json.dumps(results, indent=2) + "\n")
    print("wrote bench.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
