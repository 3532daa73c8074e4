"""The end of a run: outcome rule, merged events.jsonl, summary.json, trajectory.png, digests.

Shared by the multi-process launcher (`wire.sim`) and the in-process harness (`wire.inproc`).
summary.json holds the run's inputs (`inputs`: every variable's effective value; `repeat`: the
command that runs it again; from `wire.sim` also `command` and `variables` as given), final_pose
with the heading in [-180, 180) as trajectory.csv, and digests that do not depend on OUT's path.

`python -m wire.summary OUT` finishes a run whose launcher died before writing its summary
(`kill -9`, a crash): the processes, ended by PR_SET_PDEATHSIG, leave their parts in `OUT/.parts/`,
and this turns them into events.jsonl, wires.vcd (VCD=1), trajectory.png and summary.json with
`"interrupted": true`, outcome `failure`, a reason naming the launcher and any process that left
no part, and every count the parts hold; then removes `.parts/` as the launcher would have. It
first waits (`--wait`, 10 s) for processes of the run still writing their parts. Exit 0 when the
summary is written (or was already there), 2 with one line for a directory that is not a run or a
run still going. Not recoverable from parts: exit codes, pids, peak RSS and CPU time (null);
wall_seconds is the span of the parts' modification times.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

from wire.config import MISSIONS, RunConfig, format_params
from wire.events import EventSink
from wire.rundir import live_pids
from wire.trace import digest

HOST_ORDER = ["world", "sonar-board", "locomotion-board", "light-board", "controller", "launcher"]


def merge_events(parts: dict[str, list[dict]]) -> list[dict]:
    """One deterministic order: virtual time, then the fixed host order, then each host's order."""
    keyed = []
    for host, events in parts.items():
        rank = HOST_ORDER.index(host) if host in HOST_ORDER else len(HOST_ORDER)
        keyed.extend(((ev.get("t", 0.0), rank, i), ev) for i, ev in enumerate(events))
    keyed.sort(key=lambda kv: kv[0])
    return [ev for _, ev in keyed]


def decide_outcome(cfg: RunConfig, stats: dict, stop: str, failure: str | None) -> tuple[str, str]:
    """The mission's success rule (INTERFACES §1 exit status)."""
    if failure:
        return "failure", failure
    mission = MISSIONS[cfg.mission]
    result = stats.get("controller", {}).get("mission_result")
    if result:
        return result[0], result[1]
    collisions = stats.get("world", {}).get("collisions", 0)
    if cfg.mission in ("wander", "light") and collisions:
        return "failure", f"{collisions} collision(s) during {cfg.mission}"
    if stop != "limit":
        return "failure", stop
    if cfg.until_s is not None:
        return "until", f"UNTIL={cfg.until_s:g} s reached"
    if mission.ends_itself:
        return "failure", f"{cfg.mission} did not finish within its limit of {mission.until_s:g} s"
    return "success", f"{cfg.mission} ran its {mission.until_s:g} s without a failure"


def build_summary(cfg: RunConfig, room_name: str, stats: dict, processes: list[dict], outcome,
                  virtual_ns: int, wall_s: float, out: Path | None, protocol_events: int) -> dict:
    ctl = stats.get("controller", {})
    sonar = stats.get("sonar-board", {})
    wld = stats.get("world", {})
    virtual_s = virtual_ns / 1e9
    summary = {
        "seed": cfg.seed, "room": room_name, "room_source": cfg.room, "sensor7": cfg.sensor7,
        "mission": cfg.mission,
        "outcome": outcome[0], "reason": outcome[1],
        "virtual_seconds": round(virtual_s, 6), "wall_seconds": round(wall_s, 3),
        "rtf": round(virtual_s / wall_s, 2) if wall_s > 0 else None,
        "processes": processes,
        "sonar": {"packets_sent": sonar.get("packets_sent", 0),
                  "packets_accepted": ctl.get("packets_accepted", 0),
                  "packets_rejected": ctl.get("packets_rejected", 0),
                  "bytes": sonar.get("bytes_sent", 0)},
        "bus": {"cycles": ctl.get("reads", 0) + ctl.get("writes", 0), "reads": ctl.get("reads", 0),
                "writes": ctl.get("writes", 0), "protocol_events": protocol_events,
                "writes_by_address": ctl.get("writes_by_address", {}),
                "monitor": ctl.get("monitor")},          # clients of bus.sock (five processes)
        "collisions": wld.get("collisions", 0),
        "distance_travelled_m": wld.get("distance_travelled_m", 0.0),
        "final_pose": normal_pose(wld.get("final_pose")),
        "map": ctl.get("map") or [],
        "navigation": ctl.get("navigation") or {},
        "faults": fault_rows(cfg, stats),
        "digests": {"bus": digest(out / f"bus.{cfg.bus_format}"), "serial": digest(out / "serial.log"),
                    "events": digest(out / "events.jsonl"), "wires": digest(out / "wires.vcd")} if out else {},
        "inputs": run_inputs(cfg),
        "repeat": repeat_command(cfg),
    }
    if ctl.get("program"):                # CONTROLLER=c or external: the program's link figures
        summary["controller_program"] = ctl["program"]
    if cfg.extra:
        # in-process behaviour options (no variable for them), as JSON can hold them
        summary["params"] = json.loads(json.dumps(cfg.extra, default=repr))
    return summary


def normal_pose(pose: list | None) -> list | None:
    """x, y, heading with the heading in [-180, 180) degrees, as trajectory.csv gives it."""
    if not pose:
        return pose
    x, y, h = pose
    return [x, y, round((h + 180.0) % 360.0 - 180.0, 2)]


def run_inputs(cfg: RunConfig) -> dict:
    """The variables that made the run, as `python -m wire.sim` takes them (null: the default;
    OUT, OVERWRITE, WATCHDOG, AFFINITY, VIEW, PAUSED and CONSOLE do not change what a run does;
    faults injected live are in the FAULTS file the run wrote). MAP and FAULTS are absolute."""
    def floats(v):
        return None if v is None else ",".join(repr(float(x)) for x in v)
    return {"MISSION": cfg.mission, "ROOM": cfg.room, "SEED": str(cfg.seed),
            "UNTIL": None if cfg.until_s is None else repr(float(cfg.until_s)),
            "SPEED": repr(float(cfg.speed)), "START": floats(cfg.start), "DEST": str(cfg.dest),
            "MAP": cfg.map_path, "TARGET": floats(cfg.target), "FAULTS": cfg.faults,
            "SENSOR7": str(cfg.sensor7), "DEFUZZ": cfg.defuzz, "TRACE": "1" if cfg.trace else "0",
            "VCD": "1" if cfg.vcd else "0", "BUSLOG": cfg.bus_format,
            "PARAMS": format_params(cfg.extra),
            "CONTROLLER": cfg.controller, "PROGRAM": cfg.program,
            "CONTROLLER_WAIT": None if cfg.controller != "external" else repr(float(cfg.controller_wait_s)),
            "SONAR": cfg.sonar, "SONAR_IMAGE": cfg.sonar_image}


def given(argv: list[str]) -> dict:
    """The launcher's command line and its VAR=value arguments, as typed (or as make passed them)."""
    import shlex
    return {"command": shlex.join(["python", "-m", "wire.sim", *argv]),
            "variables": {k: v for k, _, v in (a.partition("=") for a in argv)}}


def repeat_command(cfg: RunConfig) -> str:
    """The command line that runs it again (into a new run directory)."""
    import shlex
    given = [f"{k}={v}" for k, v in run_inputs(cfg).items() if v is not None]
    return shlex.join(["python", "-m", "wire.sim", *given])


def fault_rows(cfg: RunConfig, stats: dict) -> list[dict]:
    """Every fault of the FAULTS file with what it did (summed over the hosts that inject it)."""
    from wire.faults import load_faults, summary_rows
    if not cfg.faults:
        return []
    return summary_rows(load_faults(cfg.faults), [s.get("faults", {}) for s in stats.values()])


def protocol_count(events: list[dict]) -> int:
    return sum(1 for ev in events if ev.get("kind") == "protocol")


def _replace(path: Path, write) -> None:
    """Write via a new file renamed over `path`: a symlink at `path` is replaced, never followed."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        os.unlink(tmp)                 # left by a writer that was killed
    except FileNotFoundError:
        pass
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o666)
    with open(fd, "w") as fh:
        write(fh)
    os.replace(tmp, path)


def write_events(out: Path, merged: list[dict]) -> None:
    def lines(fh):
        for ev in merged:
            fh.write(EventSink.dumps(ev) + "\n")
    _replace(out / "events.jsonl", lines)


def write_summary(out: Path, summary: dict) -> None:
    def body(fh):
        json.dump(summary, fh, indent=2, sort_keys=False)
        fh.write("\n")
    _replace(out / "summary.json", body)


def landmark_positions(rows: list[tuple], events: list[dict]) -> list[tuple]:
    """Where the robot truly was when the controller recorded each map node (for the plot)."""
    marks = []
    for ev in events:
        if ev.get("kind") != "node" or not rows:
            continue
        i = min(range(len(rows)), key=lambda k: abs(rows[k][0] - ev["t"]))
        marks.append((rows[i][1], rows[i][2], ev.get("type", ""), str(ev.get("node", ""))))
    return marks


def plot_run(out: Path, room, events: list[dict]) -> None:
    """trajectory.png from trajectory.csv, with the map's nodes where the robot recorded them."""
    csv = out / "trajectory.csv"
    if not csv.exists():
        return
    from world.plot import map_node_count, plot_trajectory
    rows = []
    with open(csv) as fh:
        next(fh)
        for line in fh:
            t, x, y, h, b = line.rstrip("\n").split(",")
            rows.append((float(t), float(x), float(y), float(h), b))
    plot_trajectory(room, rows, str(out / "trajectory.png"), landmarks=landmark_positions(rows, events),
                    target=room.target, map_nodes=map_node_count(out))


# --------------------------------------------------------------------------------------- interrupted runs
PROCESS_NAMES = HOST_ORDER[:-1]          # the five processes (the launcher leaves no part)


class NotARun(Exception):
    """OUT is not a run directory whose parts can be summarised (one line, exit 2)."""


def read_parts(parts: Path) -> tuple[dict, dict, dict]:
    """Each process's stats and events from `.parts/`, and what its part was: written, missing or
    unreadable (cut short by a kill: events keep the lines before the cut)."""
    stats, events, state = {}, {}, {}
    for name in PROCESS_NAMES:
        sf, ef = parts / f"{name}.stats.json", parts / f"{name}.events.jsonl"
        stats[name], events[name], state[name] = {}, [], "missing"
        if sf.exists():
            try:
                stats[name], state[name] = json.loads(sf.read_text()), "written"
            except (ValueError, UnicodeDecodeError):
                state[name] = "unreadable"
        if ef.exists():
            for line in ef.read_bytes().splitlines():
                try:
                    events[name].append(json.loads(line))
                except ValueError:
                    break
    return stats, events, state


def interrupted_reason(state: dict) -> str:
    """The launcher failed first; a process with no part did not end cleanly either."""
    reason = "interrupted: the launcher died before writing the summary (made from the parts by wire.summary)"
    lost = [f"{n} ({s})" for n, s in state.items() if s != "written"]
    if lost:
        reason += f"; no usable part from {', '.join(lost)}: its counts are 0"
    return reason


def _load_config(out: Path) -> dict:
    cfg_file = out / ".parts" / "config.json"
    if not cfg_file.is_file():
        raise NotARun(f"{out}: not a run directory with parts to summarise (no .parts/config.json)")
    try:
        return json.loads(cfg_file.read_text())
    except (ValueError, UnicodeDecodeError) as exc:
        raise NotARun(f"{cfg_file}: unreadable ({exc})") from None


def _room(cfg: RunConfig):
    from world.room import RoomError, load_room
    try:
        return load_room(cfg.room)       # as the processes loaded it (config.json's room_path)
    except (RoomError, OSError):
        return None


def _wall_span(parts: Path) -> float:
    times = [p.stat().st_mtime for p in parts.iterdir()]
    return max(times) - (parts / "config.json").stat().st_mtime if times else 0.0


def summary_from_parts(out: Path) -> dict:
    """Write what the launcher would have written, from `out/.parts/` (see the module docstring)."""
    from wire.vcd import PIN_HOSTS, write_vcd
    from wire.vcd import load as load_pins
    cfgd = _load_config(out)
    try:
        cfg = RunConfig.from_dict(cfgd["run"])
    except (KeyError, TypeError) as exc:
        raise NotARun(f"{out}/.parts/config.json: not a run's configuration ({exc})") from None
    parts = out / ".parts"
    stats, events, state = read_parts(parts)
    virtual_ns = stats["world"].get("virtual_ns", 0)
    processes = [{"name": n, "pid": None, "exit_code": None, "peak_rss_kb": None, "cpu_seconds": None,
                  "part": state[n]} for n in PROCESS_NAMES]
    reason = interrupted_reason(state)
    events["launcher"] = [{"t": virtual_ns / 1e9, "kind": "interrupted", "name": "launcher", "reason": reason}]
    pin_parts = [parts / f"{n}.pins" for n in PIN_HOSTS]
    if cfg.trace and cfg.vcd and all(p.exists() for p in pin_parts):
        write_vcd(out / "wires.vcd", [load_pins(p) for p in pin_parts])
    merged = merge_events(events)
    write_events(out, merged)
    room = _room(cfg)
    if room is not None:
        try:
            plot_run(out, room, events["controller"])
        except Exception as exc:       # a plot must never lose the summary
            print(f"summary: trajectory.png not drawn: {exc}", file=sys.stderr)
    if (out / "faults.toml").is_file():    # faults injected live (wire/control.py) and the run's own
        cfg.faults = str((out / "faults.toml").resolve())
    try:
        fault_rows(cfg, stats)
    except Exception as exc:           # the fault file moved or changed since the run
        print(f"summary: faults not listed: {exc}", file=sys.stderr)
        cfg.faults = None
    summary = build_summary(cfg, room.name if room else Path(cfg.room).stem, stats, processes,
                            ("failure", reason), virtual_ns, _wall_span(parts), out, protocol_count(merged))
    if "argv" in cfgd:
        summary.update(given(cfgd["argv"]))
    summary["interrupted"] = True
    write_summary(out, summary)
    shutil.rmtree(parts)
    return summary


def wait_for_processes(out: Path, wait_s: float) -> list[int]:
    """The run's processes still alive after up to `wait_s` (they write their parts as they end)."""
    deadline = time.monotonic() + wait_s
    while (pids := live_pids(out)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return pids


def main(argv=None) -> int:
    from wire.console import survive_closed_output
    survive_closed_output()
    ap = argparse.ArgumentParser(prog="python -m wire.summary",
                                 description="Write summary.json for a run whose launcher died, from OUT/.parts/.")
    ap.add_argument("out", help="the run directory")
    ap.add_argument("--wait", type=float, default=10.0, help="seconds to wait for the run's processes to end")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if not out.is_dir():
        print(f"summary: {out}: not a directory", file=sys.stderr)
        return 2
    if (out / "summary.json").exists() and not (out / ".parts").exists():
        print(f"summary: {out}/summary.json is already there (the launcher wrote it); nothing to do")
        return 0
    try:
        _load_config(out)
        pids = wait_for_processes(out, max(0.0, args.wait))
        if pids:
            raise NotARun(f"{out}: the run is still going (pids {', '.join(map(str, pids))}); "
                          f"its launcher writes the summary")
        s = summary_from_parts(out)
    except NotARun as exc:
        print(f"summary: {exc}", file=sys.stderr)
        return 2
    print(f"summary: {out}/summary.json written: {s['outcome']} ({s['reason']}), "
          f"{s['virtual_seconds']:.1f} virtual s, {s['bus']['cycles']} bus cycles")
    return 0


if __name__ == "__main__":
    sys.exit(main())
