"""One process of a run: `python -m wire.proc <name> --config <run>/.parts/config.json --fd ...`.

Each process hosts one `wire.hosts` host and runs that host's loop (beside it, in its file) on
its inherited channels, speaking the frames of `wire.messages`. It ends on STOP, on SIGTERM (or
another of ENDING_SIGNALS: exit 128 + n), or when a neighbour's channel closes (exit status 3:
"peer lost"), always writing its files and its `.parts/<name>.*` first. It reports its virtual
time and what it waits for in `.parts/progress` for the launcher's watchdog.
"""
from __future__ import annotations

import argparse
import ctypes
import json
import signal
import sys
from pathlib import Path

from wire.channel import Channel, ChannelClosed
from wire.console import survive_closed_output
from wire.config import RunConfig
from wire.progress import NoProgress, Progress

EXIT_PEER_LOST = 3
# Signals whose default action would end a process without its files: each ends it cleanly instead.
# Every one a handler can take, but the faults of the code itself (SIGSEGV, SIGBUS, SIGFPE, SIGILL,
# SIGABRT, SIGSYS, SIGTRAP: a handler that returns would run the fault again) and SIGXFSZ (the
# files could not be written anyway); those and SIGKILL end the process as a crash does, and the
# launcher keeps every count of the others.
ENDING_SIGNALS = (signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR1, signal.SIGUSR2,
                  signal.SIGALRM, signal.SIGIO, signal.SIGPWR, signal.SIGVTALRM, signal.SIGPROF,
                  signal.SIGXCPU, signal.SIGSTKFLT, *range(signal.SIGRTMIN, signal.SIGRTMAX + 1))
BOARDS = ("sonar-board", "locomotion-board", "light-board", "controller")


def signal_name(signum: int) -> str:
    """SIGTERM, ..., SIGRTMIN+3 (the real-time signals have no names of their own)."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"SIGRTMIN+{signum - signal.SIGRTMIN}"


def die_with_parent() -> None:
    """Ask Linux to SIGTERM this process if the launcher dies, so nothing is orphaned."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
    except OSError:
        pass


# --------------------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m wire.proc")
    ap.add_argument("name", choices=["world", *BOARDS])
    ap.add_argument("--config", required=True)
    ap.add_argument("--fd", action="append", default=[], help="role=fd")
    ap.add_argument("--line", help="sonar line pty path (controller)")
    args = ap.parse_args(argv)
    die_with_parent()
    survive_closed_output()                                 # a closed terminal or pipe costs no file
    signal.signal(signal.SIGINT, signal.SIG_IGN)            # the launcher handles Ctrl-C
    for sig in ENDING_SIGNALS:                              # end the loop, write files, exit 128+n
        signal.signal(sig, lambda signum, _: sys.exit(128 + signum))
    cfg_path = Path(args.config)
    cfgd = json.loads(cfg_path.read_text())
    cfg = RunConfig.from_dict(cfgd["run"])
    out = Path(cfgd["out_dir"])
    parts = cfg_path.parent
    fds = {k: int(v) for k, v in (s.split("=") for s in args.fd)}
    host, code, monitor = None, 0, None
    try:
        host, loop, monitor = build(args.name, cfg, cfgd, out, fds, args.line)
        if getattr(host, "pins", None) is not None and host.pins.enabled:
            host.pins.spill_to(parts / f"{args.name}.pins.data")
        loop()
    except ChannelClosed as exc:
        sys.stderr.write(f"{args.name}: lost {exc} channel, ending\n")
        code = EXIT_PEER_LOST
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        # Held from here: a second signal must not cut the record short. The host's traces are
        # flushed (into the bus monitor too) before any channel closes.
        signal.pthread_sigmask(signal.SIG_BLOCK, ENDING_SIGNALS)
        if host is not None:
            finish(host, out, parts, args.name, monitor)
        if monitor is not None:
            monitor.close()
    return code


def build(name: str, cfg: RunConfig, cfgd: dict, out: Path, fds: dict[str, int], line: str | None):
    """This process's host, its loop on the inherited channels, and the bus monitor (controller)."""
    def ch(role: str, peer: str) -> Channel:
        return Channel.from_fd(fds[role], peer)

    def room():
        from world.room import load_room
        return load_room(cfgd["room_path"])

    progress = Progress(Path(cfgd["progress"]), name) if cfgd.get("progress") else NoProgress()
    if name == "world":
        from wire.hosts.world import WorldHost, run_world
        host = WorldHost(cfg, room())
        chans = {n: ch(n, n) for n in BOARDS}
        control = None
        if "control" in fds:                  # VIEW or PAUSED: pause, step, SPEED, live faults
            from wire.control import WorldControl
            control = WorldControl(fds["control"], cfg, host, out, progress,
                                   Path(cfgd["progress"]) if cfgd.get("progress") else None)
        if cfgd.get("view_sock"):
            from wire.tap import Tap, TappedProgress, world_snapshot
            progress = TappedProgress(progress, Tap(cfgd["view_sock"]), world_snapshot(host, control))
            if control is not None:
                control.progress = progress
        return host, lambda: run_world(host, chans, cfg, progress, control), None
    if name == "sonar-board":
        from wire.hosts.sonar import SonarHost, SonarLine, run_sonar, world_ping
        tick, frames = ch("tick", "world"), ch("frames", "controller")
        sonar_line = SonarLine(fds["line"], fds["line_slave"], fds["mon"], fds["mon_slave"])
        host = SonarHost(cfg, ping=world_ping(tick), line_out=sonar_line.write)
        return host, lambda: run_sonar(host, tick, frames, progress), None
    if name == "locomotion-board":
        from wire.hosts.locomotion import LocomotionHost, run_locomotion
        host = LocomotionHost(cfg)
        tick, bus = ch("tick", "world"), ch("bus", "controller")
        return host, lambda: run_locomotion(host, tick, bus, progress), None
    if name == "light-board":
        from wire.hosts.light import LightHost, run_light, world_ldr
        world, bus = ch("tick", "world"), ch("bus", "controller")
        host = LightHost(cfg, ldr_source=None)
        host.ldr_source = world_ldr(host, world)
        host.progress = progress
        return host, lambda: run_light(host, world, bus, progress), None
    from wire.busmaster import RemoteBoard
    from wire.hosts.controller import ControllerHost, LineClient, run_controller
    line_client = LineClient(line)
    targets = {"locomotion-board": RemoteBoard(ch("bus-locomotion", "locomotion")),
               "light-board": RemoteBoard(ch("bus-light", "light"), posted=False)}
    host = ControllerHost(cfg, room(), out if cfg.trace else None, targets,
                          line_in=line_client.read, hold=True)

    def settings_restored(n: int) -> None:        # another tool changed the line's settings
        if n <= 100:                              # the first 100 times an event, then only counted
            host.events.protocol("sonar-serial", "line-settings-changed", restored=n)
    line_client.on_restored = settings_restored
    host.progress = progress
    monitor = None
    if cfg.trace:
        from wire.busmonitor import MonitorServer
        monitor = MonitorServer(str(out / "bus.sock"))
        host.bus_trace.listeners.append(monitor.publish)
    if cfg.console:                           # CONSOLE=1: the listing's printf, live
        from wire.tap import console_echo
        console_echo(host, sys.stdout)
    if cfgd.get("view_sock"):
        from wire.tap import Tap, TappedProgress, controller_snapshot
        progress = TappedProgress(progress, Tap(cfgd["view_sock"]), controller_snapshot(host))
    world, frames = ch("tick", "world"), ch("frames", "sonar")
    return host, lambda: run_controller(host, world, frames, cfg, progress), monitor


def finish(host, out: Path, parts: Path, name: str, monitor=None) -> None:
    """Write the host's files and its part of the run's events and statistics."""
    host.write_files(out)
    if getattr(host, "pins", None) is not None and host.pins.enabled:
        host.pins.save(parts / f"{name}.pins")
    stats = host.stats()
    if monitor is not None:
        stats["monitor"] = monitor.stats()
    if name == "world":
        stats["virtual_ns"] = getattr(host, "virtual_ns", 0)
        stats["stop"] = getattr(host, "stop", "lost")
        stats["first_quantum_at"] = getattr(host, "first_quantum_at", None)
        stats["loop_wall_s"] = getattr(host, "loop_wall_s", None)
    (parts / f"{name}.stats.json").write_text(json.dumps(stats))
    with open(parts / f"{name}.events.jsonl", "w") as fh:
        for ev in host.events.events:
            fh.write(json.dumps(ev) + "\n")


if __name__ == "__main__":
    sys.exit(main())
