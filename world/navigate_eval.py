"""Navigation to the thesis's node 5 from random starts (6.3.5, Fig. 83), measured and classified.

`python -m world.navigate_eval --starts 20 [--first 1000] [--jobs 1] [--json FILE]` maps
thesis-fig81 once (seed 1, the map of the README's 6.3.3 row), then runs MISSION=navigate with
DEST=4 (the thesis numbers landmarks from 1: its node 5 is location.map node 4) from random poses
on the room's floor at any heading, and says for each whether the robot stopped at node 5, i.e.
within AT_NODE_M of where the map run recorded node 4. A failure is classified: no wall locked,
never localised, localised but stopped elsewhere (which node it took for the destination),
stuck (world/stuck.py), or the time limit. Seeds: the map run uses 1, the starts `--first` on.
"""
from __future__ import annotations

import argparse
import bisect
import json
import math
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from world import roomgen

INCH = 0.0254
AT_NODE_M = 0.3
DEST = 4
FIG81_IN = [(0, 56), (0, 0), (135, 0), (135, 102), (79, 102), (79, 56)]    # counter-clockwise
UNTIL_S = 500.0


def node_places(summary: dict) -> dict[int, tuple[float, float]]:
    """Where the robot was (true pose) when the map run added each node."""
    tr = summary["trajectory"]
    ts = [r[0] for r in tr]
    out = {}
    for e in summary["events"]:
        if e["kind"] == "node" and e["node"] not in out:
            r = tr[max(0, bisect.bisect_right(ts, e["t"]) - 1)]
            out[e["node"]] = (r[1], r[2])
    return out


def make_map(out: Path) -> tuple[str, tuple[float, float]]:
    from wire.inproc import run_inprocess
    s = run_inprocess("map", "thesis-fig81", seed=1, out_dir=out)
    assert s["outcome"] == "success", s["reason"]
    return str(out / "location.map"), node_places(s)[DEST]


def one_run(args: tuple) -> dict:
    seed, start, map_path, place = args
    from wire.inproc import run_inprocess
    s = run_inprocess("navigate", "thesis-fig81", seed=seed, until_s=UNTIL_S, start=start,
                      map_path=map_path, dest=DEST)
    ev = s["events"]
    locks = [e["side"] for e in ev if e["kind"] == "edge-lock"]
    localised = [e for e in ev if e["kind"] == "localised"]
    stuck = [e for e in ev if e["kind"] == "stuck"]
    x, y, _ = s["final_pose"]
    off = math.dist((x, y), place)
    rec = {"seed": seed, "start": start, "side": locks[0] if locks else None,
           "outcome": s["outcome"], "reason": s["reason"], "t": s["virtual_seconds"],
           "localised_at": localised[0].get("node") if localised else None,
           "off_m": round(off, 3)}
    if s["outcome"] == "success" and off <= AT_NODE_M:
        return {**rec, "ok": True, "cause": ""}
    if not locks:
        cause = "no wall locked"
    elif stuck:
        cause = f"stuck ({stuck[0]['what']}) in {stuck[0]['behaviour']}"
    elif not localised:
        cause = f"not localised in {s['virtual_seconds']:g} s"
    elif s["outcome"] == "success":
        cause = (f"localised on the wrong node (at node {localised[0].get('node')}): it counted its "
                 f"way to a landmark it took for node 5 and {s['reason']}, {off:.2f} m from node 5")
    else:
        cause = f"localised, did not stop: {s['reason']}"
    return {**rec, "ok": False, "cause": cause}


def starts(n: int, first: int) -> list[tuple[int, tuple[float, float, float]]]:
    spec = roomgen.Spec(0, [(x * INCH, y * INCH) for x, y in FIG81_IN])
    rng = np.random.default_rng([81, first])
    return list(zip(range(first, first + n), spec.start_poses(rng, n)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m world.navigate_eval", description=__doc__.split("\n")[0])
    ap.add_argument("--starts", type=int, default=20)
    ap.add_argument("--first", type=int, default=1000, help="seed of the first start (tests use < 1000)")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--json", help="append every run's record here as it ends (JSON lines)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        map_path, place = make_map(Path(tmp) / "map")
        print(f"map: thesis-fig81 seed 1; node 4 (the thesis's node 5) recorded at "
              f"({place[0]:.2f}, {place[1]:.2f}) m")
        jobs = [(seed, pose, map_path, place) for seed, pose in starts(a.starts, a.first)]
        results = []
        with ProcessPoolExecutor(max_workers=a.jobs) as ex:
            for r in ex.map(one_run, jobs):
                results.append(r)
                print(f"seed {r['seed']} start {r['start']} {str(r['side']):5s} "
                      f"{'ok' if r['ok'] else 'FAIL ' + r['cause']} ({r['off_m']} m, {r['t']:g} s)",
                      flush=True)
                if a.json:
                    with open(a.json, "a") as fh:
                        fh.write(json.dumps(r) + "\n")
    n_ok = sum(r["ok"] for r in results)
    for side in ("left", "right"):
        rs = [r for r in results if r["side"] == side]
        print(f"{side}-wall locks: {sum(r['ok'] for r in rs)} of {len(rs)} at node 5")
    print(f"all: {n_ok} of {len(results)} ({100 * n_ok / max(1, len(results)):.0f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
