"""What a Dask worker does for one run: start it in a child process, bound its wall time, and turn
its run directory into one table row (`execute`). Every way a run can end is a row: a normal end
(the summary's outcome and reason), bad input (exit 2, the launcher's line), a crash (a signal or
a traceback, no summary), a timeout (SIGTERM, so the launcher still writes the summary; SIGKILL
after TERM_GRACE_S). The table orders the columns (wire/campaign/table.py; README "Campaigns").
"""
from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

TERM_GRACE_S = 15.0
FUZZY_TOLERANCE_M = 0.25           # wire.fuzzy_compare's "reached": within this of the target
MAP_LEG_TOLERANCE = 0.25           # a map is correct when every leg is within +-25 % (README 6.3.3)
MAX_LEGS = 8                       # map_err_leg<i>_in columns for rooms with known landmarks
CHILD_ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
             "MPLBACKEND": "Agg"}

# columns that depend on the machine and its load, not on the run (left out of "same table")
WALL_COLUMNS = ("wall_s", "rtf")


def run_dir(out_root: str | Path, key: str) -> Path:
    return Path(out_root) / "runs" / key[:16]


def execute(run: dict, out_root: str, runner: str, timeout_s: float) -> dict:
    """One run, start to row. Runs on a worker; `out_root` is the campaign's output directory
    as the worker sees it."""
    rdir = run_dir(out_root, run["key"])
    if rdir.exists():
        shutil.rmtree(rdir)                  # an attempt cut short earlier: start clean
    rdir.mkdir(parents=True)
    sim_out = rdir / "sim"
    argv = [f"{k}={v}" for k, v in run["variables"].items()] + [f"OUT={sim_out}"]
    if run["faults_toml"]:
        (rdir / "faults.toml").write_text(run["faults_toml"])
        argv.append(f"FAULTS={rdir / 'faults.toml'}")
    (rdir / "run.json").write_text(json.dumps(run, indent=1) + "\n")
    cmd = [sys.executable, "-m", "wire.campaign.child", runner, str(os.getpid()), *argv]
    t0 = time.monotonic()
    timed_out = False
    with open(rdir / "stdout.log", "wb") as so, open(rdir / "stderr.log", "wb") as se:
        p = subprocess.Popen(cmd, stdout=so, stderr=se, stdin=subprocess.DEVNULL, env=CHILD_ENV,
                             start_new_session=True, cwd=out_root)
        try:
            code = p.wait(timeout_s)
        except subprocess.TimeoutExpired:
            timed_out = True
            code = _stop(p)
    wall = time.monotonic() - t0
    summary = _summary(sim_out)
    stderr = _tail(rdir / "stderr.log")
    return make_row(run, summary, code, timed_out, timeout_s, stderr, wall,
                    os.path.relpath(rdir, out_root), sim_out)


def _stop(p: subprocess.Popen) -> int:
    """SIGTERM to the launcher (it then ends its processes in order and writes the summary),
    SIGKILL to the whole group if it lingers."""
    try:
        os.kill(p.pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    try:
        return p.wait(TERM_GRACE_S)
    except subprocess.TimeoutExpired:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        return p.wait()


def _summary(sim_out: Path) -> dict | None:
    try:
        return json.loads((sim_out / "summary.json").read_text())
    except (OSError, ValueError):
        return None


def _tail(path: Path) -> str:
    """The last meaningful stderr line (a traceback's exception, the launcher's exit-2 line)."""
    try:
        lines = [l.strip() for l in path.read_text(errors="replace").splitlines() if l.strip()]
    except OSError:
        return ""
    return lines[-1][:300] if lines else ""


# ------------------------------------------------------------------ the row

def base_row(run: dict) -> dict:
    v = run["variables"]
    row = {"index": run["index"], "key": run["key"][:16],
           "mission": v.get("MISSION", "map"), "room": v.get("ROOM", "thesis-fig81"),
           "seed": int(v.get("SEED", "1")), "until_s": float(v["UNTIL"]) if "UNTIL" in v else None}
    for name, value in run["axes"].items():
        if name not in ("MISSION", "ROOM", "SEED"):
            row[name] = value
    return row


def failed_row(run: dict, error: str, reason: str) -> dict:
    """A run that left no row of its own (its worker died, the task itself failed)."""
    return {**base_row(run), "outcome": "failure", "reason": reason, "error": error}


def make_row(run, summary, code, timed_out, timeout_s, stderr, wall, rel_dir, sim_out) -> dict:
    row = base_row(run)
    if timed_out:
        error = "timeout"
        reason = f"timeout: still running after {timeout_s:g} s of wall time"
        if summary:
            reason += f" (stopped at {summary['virtual_seconds']:g} virtual s)"
    elif summary is None:
        error = "bad-input" if code == 2 else "crashed"
        how = f"signal {-code}" if code < 0 else f"exit status {code}"
        reason = f"{'refused' if code == 2 else 'crashed'} ({how}), no summary.json" + (f": {stderr}" if stderr else "")
    else:
        error, reason = "", summary["reason"]
    row.update({"outcome": summary["outcome"] if summary and not timed_out else "failure",
                "reason": reason, "error": error, "exit_code": code})
    row["wall_s"] = round(wall, 2)
    if summary:
        row.update(summary_columns(summary, sim_out))
    row["run_dir"] = rel_dir
    return row


def summary_columns(s: dict, sim_out: Path) -> dict:
    vs = s.get("virtual_seconds") or 0.0
    wall = s.get("wall_seconds") or 0.0
    out = {"virtual_s": vs, "rtf": round(vs / wall, 2) if wall else None,
           "collisions": s.get("collisions", 0), "distance_m": s.get("distance_travelled_m"),
           "sonar_packets_accepted": s.get("sonar", {}).get("packets_accepted"),
           "sonar_packets_rejected": s.get("sonar", {}).get("packets_rejected"),
           "protocol_events": s.get("bus", {}).get("protocol_events")}
    faults = s.get("faults") or []
    out["faults_fired"] = ";".join(f"{f['id']}={f['count']}" for f in faults) or ""
    out["faults_count"] = sum(f["count"] for f in faults)
    out["faults_never_fired"] = ";".join(f["id"] for f in faults if not f["fired"]) or ""
    out.update(map_columns(s))
    out.update(target_columns(s, sim_out))
    for k in ("events", "bus", "serial", "wires"):
        out[f"digest_{k}"] = (s.get("digests") or {}).get(k)
    return out


def map_columns(s: dict) -> dict:
    """Map correctness against the room's true landmarks (world/landmarks.py), map runs only:
    node count, types in order, each leg's error (robot distance_to_next, signed as %ld prints
    it, - true edge, inches)."""
    from world.landmarks import GROUND_TRUTH
    truth = GROUND_TRUTH.get(s.get("room"))
    if s.get("mission") != "map":
        return {}
    nodes = s.get("map") or []
    out = {"map_nodes": len(nodes)}
    if not truth:
        return out
    edges = truth["edges_in"]
    out["map_types_ok"] = [n.get("type") for n in nodes] == truth["types"]
    errs = []
    for i in range(MAX_LEGS):
        if i < len(edges):
            e = (_long32(nodes[i]["distance_to_next"]) - edges[i]) if i < len(nodes) else None
            out[f"map_err_leg{i + 1}_in"] = e
            if e is not None:
                errs.append(abs(e) / edges[i])
    out["map_mean_abs_err_pct"] = round(100 * sum(errs) / len(errs), 2) if errs else None
    out["map_max_abs_err_pct"] = round(100 * max(errs), 2) if errs else None
    out["map_correct"] = bool(out["map_types_ok"] and len(errs) == len(edges)
                              and max(errs) <= MAP_LEG_TOLERANCE)
    return out


def _long32(d: int) -> int:
    """A location.map distance (unsigned long) as the listing prints it (%ld): a backwards leg
    of -9 in is stored as 4294967287."""
    return d - (1 << 32) if d >= 1 << 31 else d


def target_columns(s: dict, sim_out: Path) -> dict:
    """fuzzy and navigate: time to the target (virtual s of a successful run); fuzzy also the
    final distance to the target, 'reached' (success, no collision, within FUZZY_TOLERANCE_M),
    path length and smoothness from trajectory.csv, what stopped it (wire.fuzzy_compare's row)."""
    mission = s.get("mission")
    if mission not in ("fuzzy", "navigate"):
        return {}
    ok = s.get("outcome") == "success"
    out = {"time_to_target_s": s.get("virtual_seconds") if ok else None}
    if mission != "fuzzy":
        return out
    from world.room import load_room
    target = s.get("inputs", {}).get("TARGET")
    goal = tuple(float(x) for x in target.split(",")) if target else load_room(s["room_source"]).target
    traj = _trajectory(sim_out / "trajectory.csv")
    if traj:
        length, turning = path_metrics(traj)
        error = math.hypot(traj[-1][1] - goal[0], traj[-1][2] - goal[1])
        out.update({"final_error_m": round(error, 3), "path_m": round(length, 3),
                    "smoothness_deg": round(turning, 1),
                    "reached": bool(ok and s.get("collisions", 0) == 0 and error <= FUZZY_TOLERANCE_M)})
    out["stopped_by"] = ",".join(_stopped_by(sim_out / "events.jsonl")) or "-"
    return out


def path_metrics(trajectory) -> tuple[float, float]:
    """(path length m, sum of |heading change| deg) of trajectory rows (t, x, y, h, ...)."""
    length = turning = 0.0
    for a, b in zip(trajectory, trajectory[1:]):
        length += math.hypot(b[1] - a[1], b[2] - a[2])
        turning += abs((b[3] - a[3] + 180.0) % 360.0 - 180.0)
    return length, turning


def _trajectory(path: Path) -> list[tuple]:
    try:
        lines = path.read_text().splitlines()[1:]
    except OSError:
        return []
    return [tuple(float(x) for x in l.split(",")[:4]) for l in lines if l]


def _stopped_by(path: Path) -> list[str]:
    found = set()
    try:
        with open(path) as fh:
            for line in fh:
                if '"protocol"' in line and ("echo-wait-stalled" in line or "sonar-stale" in line):
                    found.add(json.loads(line).get("what"))
    except OSError:
        pass
    return [w for w in ("echo-wait-stalled", "sonar-stale") if w in found]
