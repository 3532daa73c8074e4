"""What each sonar saw at chosen moments of a run: `python -m world.snapshot RUN_DIR T [T ...]`.

For each virtual time T (seconds) it takes the robot's true pose from `trajectory.csv` (the last
row at or before T, rows every 0.1 s: the title says the row's time) and the last packet the controller had accepted at or before T from
`sonar.csv`, and draws the nine beams and their readings over the room (`sonar-<T>.png` in the
run directory, T to the ns as given: 2.61 and 2.610002 are two files). The title gives T, the
packet's acceptance time and its age (T minus that time), each to the digits it has;
before the first accepted packet the beams are drawn without readings and the title says so.

Refused, each with one line on stderr and exit 2 (no traceback): a T that is not a number, a T
outside the run (trajectory.csv's first to last time), a RUN_DIR that is missing or lacks
summary.json / trajectory.csv / sonar.csv, or whose files cannot be read. `--help` exits 0.
"""
from __future__ import annotations

import argparse
import bisect
import csv
import json
import sys
from pathlib import Path


class SnapshotError(Exception):
    """A run directory or a time that cannot be drawn (one line, exit 2)."""


def _rows(path: Path) -> list[list[str]]:
    if not path.is_file():
        raise SnapshotError(f"{path.parent}: no {path.name} (not a run directory?)")
    with open(path) as fh:
        return list(csv.reader(fh))[1:]


class Run:
    """A run directory's summary, true poses and accepted sonar packets."""

    def __init__(self, run_dir: Path):
        if not run_dir.is_dir():
            raise SnapshotError(f"{run_dir}: no such run directory")
        try:
            self.summary = json.loads((run_dir / "summary.json").read_text())
        except FileNotFoundError:
            raise SnapshotError(f"{run_dir}: no summary.json (not a run directory?)") from None
        except (OSError, ValueError) as exc:
            raise SnapshotError(f"{run_dir}/summary.json: unreadable: {exc}") from None
        try:
            self.traj = [(float(r[0]), float(r[1]), float(r[2]), float(r[3]))
                         for r in _rows(run_dir / "trajectory.csv")]
            self.sonar = [(float(r[0]), [int(v) for v in r[1:10]]) for r in _rows(run_dir / "sonar.csv")]
        except (ValueError, IndexError) as exc:
            raise SnapshotError(f"{run_dir}: a trajectory.csv or sonar.csv row is malformed: {exc}") from None
        if not self.traj:
            raise SnapshotError(f"{run_dir}: trajectory.csv has no rows")
        self.dir = run_dir
        self.t0, self.t1 = self.traj[0][0], self.traj[-1][0]

    def pose_at(self, t: float) -> tuple[float, float, float]:
        return self.traj[self._row_at(t)][1:]

    def pose_time(self, t: float) -> float:
        """The time of the trajectory.csv row pose_at(t) takes (every 0.1 s, and the run's end)."""
        return self.traj[self._row_at(t)][0]

    def _row_at(self, t: float) -> int:
        return max(bisect.bisect_right([p[0] for p in self.traj], t) - 1, 0)

    def packet_at(self, t: float) -> tuple[float, list[int]] | None:
        """The last packet accepted at or before t; None before the first."""
        k = bisect.bisect_right([s[0] for s in self.sonar], t) - 1
        return self.sonar[k] if k >= 0 else None


def seconds(t: float, decimals: int = 2) -> str:
    """Virtual seconds with at least `decimals` decimals and as many more (to the ns) as T or a
    packet's time has: 2.61 and 2.610002 are two different moments and read as two."""
    text = f"{round(t, 9):.9f}".rstrip("0")
    whole, _, frac = text.partition(".")
    return f"{whole}.{frac.ljust(decimals, '0')}" if decimals else text.rstrip(".")


def describe(t: float, packet) -> str:
    if packet is None:
        return f"t = {seconds(t)} s: no sonar packet accepted yet"
    at = packet[0]
    return f"t = {seconds(t)} s: packet accepted at {seconds(at)} s ({seconds(t - at)} s old)"


def snapshot(run_dir: Path, t: float) -> Path:
    from world.plot import plot_sonar
    from world.room import RoomError, load_room
    run = Run(Path(run_dir))
    if not run.t0 <= t <= run.t1:
        raise SnapshotError(f"t = {t:g} s is outside the run ({run.t0:g} .. {run.t1:g} s)")
    try:
        room = load_room(run.summary.get("room_source", run.summary.get("room", "")))
    except RoomError as exc:
        raise SnapshotError(f"{run.dir}: the run's room: {exc}") from None
    packet = run.packet_at(t)
    out = run.dir / f"sonar-{seconds(t, 0)}.png"     # one file per distinct T (not T:g's 6 digits)
    plot_sonar(room, run.pose_at(t), packet[1] if packet else None, str(out),
               sensor7_deg=run.summary.get("sensor7", 300),
               note=f"pose at {seconds(run.pose_time(t), 1)} s; {describe(t, packet)}")
    return out


def _parser() -> argparse.ArgumentParser:
    first, _, rest = __doc__.partition("\n\n")
    p = argparse.ArgumentParser(prog="python -m world.snapshot", description=first,
                                epilog=rest.strip(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run directory (OUT of a run)")
    p.add_argument("times", metavar="T", nargs="+", help="virtual seconds")
    return p


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        _parser().print_help()
        return 0
    if len(argv) < 2:
        print("usage: python -m world.snapshot RUN_DIR T [T ...]  (T in virtual seconds)", file=sys.stderr)
        return 2
    try:
        times = [float(a) for a in argv[1:]]
    except ValueError:
        print(f"snapshot: times must be numbers of virtual seconds: {argv[1:]}", file=sys.stderr)
        return 2
    try:
        for t in times:
            print(snapshot(Path(argv[0]), t))
    except SnapshotError as exc:
        print(f"snapshot: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
