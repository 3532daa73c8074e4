"""Acoustics cost per ping against the number of wall faces (issue 11): `python -m wire.bench_acoustics [--model c numpy]`.

A generated room of n wall faces: a hall with a closed outer wall (4 faces) and box obstacles
(4 faces each) on a 2 m grid, free-standing partitions for the remainder, and two circular
posts; the hall grows with n, so the density of walls is that of a furnished room. Also the
"dense" room: a 6 x 6 m box whose four walls are cut into n collinear pieces, so that every face
is within range of every pose (the worst case for culling by range).

Measured: ms per ping (min over repetitions of a fixed stream of random poses, three transducers
fired per ping in the firmware's groups) and the peak traced memory (tracemalloc: numpy's arrays
included) of building the model and pinging. Never asserts.
"""
from __future__ import annotations

import argparse
import json
import math
import random
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

GROUPS = ([0, 3, 6], [1, 4, 7], [2, 5, 8])
SPACING_M = 2.0


def hall_toml(n_walls: int, posts: int = 2) -> str:
    """A room file of exactly n_walls faces (n_walls >= 4): outer wall, boxes, partitions, posts."""
    if n_walls < 4:
        raise ValueError("a hall needs at least its 4 outer faces")
    boxes, partitions = divmod(n_walls - 4, 4)
    cells = boxes + partitions + posts
    cols = max(3, math.ceil(math.sqrt(cells + 1)))
    rows = max(3, math.ceil((cells + 1) / cols))
    w, h = cols * SPACING_M, rows * SPACING_M
    out = [f'name = "hall-{n_walls}"', "[robot]", f"start = [{SPACING_M}, {SPACING_M}, 0.0]",
           "[[wall]]", f"points = [[0, 0], [{w}, 0], [{w}, {h}], [0, {h}]]", "closed = true",
           'material = "rough"']
    free = [(c, r) for r in range(rows) for c in range(cols)]
    for i in range(cells):
        c, r = free[i]
        x, y = (c + 0.5) * SPACING_M, (r + 0.5) * SPACING_M
        if i < boxes:
            mat = ("smooth", "rough", "absorbent")[i % 3]
            out += ["[[obstacle]]", 'shape = "box"', f"centre = [{x}, {y}]", "size = [0.6, 0.4]",
                    f"angle = {(i * 37) % 90}", f'material = "{mat}"']
        elif i < boxes + partitions:
            out += ["[[wall]]", f"points = [[{x - 0.4}, {y - 0.3}], [{x + 0.4}, {y + 0.3}]]",
                    'material = "smooth"']              # glass partitions (named: rough is the default)
        else:
            out += ["[[obstacle]]", 'shape = "circle"', f"centre = [{x}, {y}]", "radius = 0.1",
                    'material = "smooth"']
    return "\n".join(out) + "\n"


def dense_toml(n_walls: int) -> str:
    """A 6 x 6 m box whose walls are cut into n_walls collinear faces (n_walls % 4 == 0)."""
    k = max(1, n_walls // 4)
    side = [i * 6.0 / k for i in range(k)]
    pts = ([[s, 0.0] for s in side] + [[6.0, s] for s in side]
           + [[6.0 - s, 6.0] for s in side] + [[0.0, 6.0 - s] for s in side])
    return (f'name = "dense-{n_walls}"\n[robot]\nstart = [3.0, 3.0, 0.0]\n[[wall]]\n'
            f'points = {json.dumps(pts)}\nclosed = true\nmaterial = "rough"\n'
            '[[obstacle]]\nshape = "circle"\ncentre = [4.5, 4.5]\nradius = 0.1\n')


def load_text(text: str):
    from world.room import load_room
    with tempfile.TemporaryDirectory(prefix="bench-acoustics-") as tmp:
        f = Path(tmp) / "room.toml"
        f.write_text(text)
        return load_room(str(f))


def random_pings(room, count: int, seed: int = 1) -> list[list[tuple[int, float, float, float]]]:
    """`count` pings at random free poses: each a fired group's (index, x, y, facing rad)."""
    from world.robot import sensor_mounts
    from world.room import pose_problem
    mounts = sensor_mounts()
    rnd = random.Random(seed)
    x0, y0, x1, y1 = room.bounds
    out = []
    while len(out) < count:
        x, y = rnd.uniform(x0, x1), rnd.uniform(y0, y1)
        if pose_problem(room, x, y):
            continue
        th = rnd.uniform(-math.pi, math.pi)
        c, s = math.cos(th), math.sin(th)
        group = GROUPS[len(out) % 3]
        out.append([(i, x + mounts[i][0] * c - mounts[i][1] * s, y + mounts[i][0] * s + mounts[i][1] * c,
                     th + mounts[i][2]) for i in group])
    return out


def acoustics_cost(n_walls: int, pings: int = 60, repeats: int = 3, reference: bool = False,
                   kind: str = "hall", model: str = "c") -> dict:
    """ms per ping (min over `repeats` runs of the same `pings` poses) and peak traced memory (MB)
    of the acoustics model in a generated room of n_walls faces. model: "c" the world's (the C
    kernel, or numpy's SonarAcoustics without one), "numpy" SonarAcoustics; reference=True
    ReferenceAcoustics."""
    from world import sonar_c
    from world.sonar import ReferenceAcoustics, SonarAcoustics
    from world.world import make_config
    room = load_text(hall_toml(n_walls) if kind == "hall" else dense_toml(n_walls))
    cfg = make_config(None)
    if reference:
        name, model = "reference", ReferenceAcoustics
    elif model == "c" and sonar_c.load() is not None:
        name, model = "c", sonar_c.CompiledAcoustics
    else:
        name, model = "numpy", SonarAcoustics
    stream = random_pings(room, pings)
    best = math.inf
    for _ in range(repeats):
        ac = model(room, cfg, seed=1)
        t0 = time.process_time()
        for sensors in stream:
            ac.echoes(sensors)
        best = min(best, time.process_time() - t0)
    tracemalloc.start()
    ac = model(room, cfg, seed=1)
    for sensors in stream[:10]:
        ac.echoes(sensors)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return {"walls": len(room.segments()), "room": kind, "model": name,
            "ms_per_ping": round(1e3 * best / pings, 3), "peak_mb": round(peak / 2 ** 20, 2)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--walls", type=int, nargs="*", default=[4, 40, 400])
    ap.add_argument("--pings", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--reference", action="store_true", help="also measure the reference model")
    ap.add_argument("--room", choices=("hall", "dense"), default="hall")
    ap.add_argument("--model", nargs="*", choices=("c", "numpy"), default=["c"],
                    help="the C kernel (the world's), numpy's SonarAcoustics, or both")
    args = ap.parse_args(argv)
    print(f"{'walls':>6} {'room':>6} {'model':>9} {'ms/ping':>9} {'peak MB':>8}")
    for n in args.walls:
        runs = [(False, m) for m in args.model] + ([(True, "numpy")] if args.reference else [])
        for ref, model in runs:
            r = acoustics_cost(n, args.pings, args.repeats, reference=ref, kind=args.room, model=model)
            print(f"{r['walls']:>6} {r['room']:>6} {r['model']:>9} {r['ms_per_ping']:>9.3f} {r['peak_mb']:>8.2f}")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
