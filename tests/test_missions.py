"""Missions end to end through wire/inproc.py: the controller on the real chip models and world."""
import math

import numpy as np
import pytest

from wire.inproc import run_inprocess
from world.room import load_room
from world.world import World

INCH = 0.0254


def test_cruise_goes_straight_through_integral_velocity_mode():
    s = run_inprocess("cruise", "empty", seed=1, until_s=8)
    traj = s["trajectory"]
    start = next(p for p in traj if p[0] >= 2.0)          # tasks start after main's 2 s wait
    end = traj[-1]
    assert end[4] == "cruise"
    moved = math.hypot(end[1] - start[1], end[2] - start[2])
    assert 0.8 < moved < 1.6                              # speed 8 counts/4.096 ms ~ 0.2 m/s
    assert abs(end[3] - start[3]) < 0.5                    # heading unchanged: a straight line
    hctl = [e for e in s["events"] if e.get("kind") == "protocol" and str(e.get("wire", "")).startswith("hctl")]
    assert hctl == []                                      # the listing's sequences are clean


def _landmarks(s) -> list[str]:
    return [e["type"] for e in s["events"] if e.get("kind") == "landmark" and e.get("stage") == "detected"]


def _pose_at(s, t: float):
    return next(p for p in s["trajectory"] if p[0] >= t)


def test_corridor_door_is_a_door_then_concave_corners():
    """6.3.2, Fig. 80: along the top wall the gap is found, driven past and told a door (the edge
    is seen again), then the room's two right-hand corners are concave."""
    s = run_inprocess("edge", "corridor-door", seed=1, until_s=75)
    assert _landmarks(s)[:3] == ["door", "concave", "concave"]
    start_t = next(e["t"] for e in s["events"]
                   if e.get("kind") == "behaviour" and e.get("behaviour") == "convex_corner_or_door")
    x = _pose_at(s, start_t)[1]
    assert 1.8 < x < 2.6                                   # the side sonar loses the wall in the gap


def test_convex_corner_of_the_l_room_is_convex():
    """thesis-fig81 from its start: concave corner 1, then the convex corner 2 (Fig. 81)."""
    s = run_inprocess("edge", "thesis-fig81", seed=1, until_s=60)
    assert _landmarks(s)[:2] == ["concave", "convex"]


def _nearest_wall(room, x: float, y: float) -> tuple[float, float]:
    """(distance, direction deg) of the nearest wall face to (x, y)."""
    best = (math.inf, 0.0)
    for w in room.segments():
        a, b = np.array(w.a), np.array(w.b)
        e = b - a
        t = np.clip(np.dot(np.array([x, y]) - a, e) / np.dot(e, e), 0, 1)
        d = float(np.linalg.norm(a + t * e - np.array([x, y])))
        if d < best[0]:
            best = (d, math.degrees(math.atan2(e[1], e[0])))
    return best


@pytest.mark.parametrize("start", [(1.0, 0.7, 30.0), (1.5, 0.5, 135.0), (3.0, 2.0, 300.0)])
def test_search_for_edge_locks_on_parallel_from_random_poses(start):
    """6.3.4, Fig. 82: drive until an edge, turn parallel to it, lock left or right."""
    s = run_inprocess("edge", "thesis-fig81", seed=3, until_s=22, start=start)
    locks = [e for e in s["events"] if e.get("kind") == "edge-lock"]
    assert locks and locks[0]["side"] in ("left", "right")
    t, x, y, heading = _pose_at(s, locks[0]["t"] + 0.5)[:4]
    dist, wall_dir = _nearest_wall(load_room("thesis-fig81"), x, y)
    assert dist < 0.75                                    # beside an edge
    off = (heading - wall_dir) % 180.0
    assert min(off, 180.0 - off) < 20.0                   # and parallel to it


def test_convex_vertex_gives_no_vertex_range_echo():
    """Past a convex corner the side sonar hears the far wall, not the vertex (no corner path
    through a convex vertex: the faces do not face each other)."""
    room = load_room("thesis-fig81")
    vertex_x = 79 * INCH
    for dx in (0.08, 0.15):
        w = World(room, seed=1, start=(vertex_x + dx, 38 * INCH, 0.0))
        side = w.ping([0, 3, 6])[2]
        ranges = [d * 340.58 / 2e9 for d in side]
        near = [r for r in ranges if r < 0.6]
        assert near == []                                  # the vertex is ~0.5 m away: not heard
        assert any(abs(r - (102 - 38 - 6) * INCH) < 0.05 for r in ranges)   # wall 3-4 ahead


def test_rough_wall_diagonal_reads_longer_when_heading_away():
    """The -60 deg diagonal along a painted (rough) wall: about the side range when parallel, and
    past Follow_Left_Wall's 18 in when the robot points 20 deg away (the heading cue the listing's
    rules need); a smooth wall at that angle gives no echo at all."""
    room = load_room("thesis-fig81")
    def diag(heading):
        w = World(room, seed=2, start=(18 * INCH, 30 * INCH, 90.0 + heading))
        vals = []
        for _ in range(10):
            e = w.ping([1, 4, 7])[2]
            vals.append(int(e[0] * 11.0592e6 / 12 / 1e9 * 13.02 / 1800) if e else None)
        return vals
    parallel = diag(0.0)
    away = diag(-20.0)
    assert all(v is not None and 12 <= v <= 15 for v in parallel)
    assert all(v is not None and 18 <= v <= 30 for v in away)


# ---- the Fig. 81 L room: Mapping (6.3.3), then Localization + Navigate on the robot's own map (6.3.5)

import re                                                    # noqa: E402
from concurrent.futures import ProcessPoolExecutor           # noqa: E402

from controller.mapfile import nodes_text, parse_location_map   # noqa: E402
from world.landmarks import GROUND_TRUTH                     # noqa: E402

NODES_TXT_LINE = re.compile(r"^(Convex|Concave|Door) NN=-?\d+ NND=-?\d+ PN=-?\d+ PND=-?\d+$")


@pytest.fixture(scope="module")
def fig81_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig81_map")
    s = run_inprocess("map", "thesis-fig81", seed=1, until_s=400, out_dir=out)
    where = {}
    for e in s["events"]:
        if e.get("kind") == "node" and e["node"] < len(s["map"]) and e["node"] not in where:
            where[e["node"]] = tuple(_pose_at(s, e["t"])[1:3])   # true pose when the node was added
    return {"summary": s, "dir": out, "where": where}


def test_the_whole_map_mission_in_five_processes_gives_the_one_process_bytes(fig81_map, tmp_path):
    """The map closes at 215.715 s by the controller's result, after the world has already ticked
    the sonar board for the next quantum (it is ticked up to one ahead): the five processes still
    leave the in-process run's bytes. (What the board ran there changed no trace in this run;
    tests/test_sonar_lookahead.py holds the drop of such a quantum's events, pins and counts.)"""
    import subprocess
    import sys
    from pathlib import Path
    out = tmp_path / "five"
    r = subprocess.run([sys.executable, "-m", "wire.sim", "MISSION=map", "ROOM=thesis-fig81", "SEED=1",
                        "UNTIL=400", f"OUT={out}"], cwd=Path(__file__).resolve().parents[1],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    one = fig81_map["dir"]
    for name in ("bus.asc", "serial.log", "sonar.csv", "trajectory.csv", "nodes.txt", "location.map"):
        assert (out / name).read_bytes() == (one / name).read_bytes(), name
    events = [line for line in (out / "events.jsonl").read_text().splitlines()
              if '"kind":"process"' not in line]
    assert events == (one / "events.jsonl").read_text().splitlines()


def test_mapping_fig81_seed1_closes_six_nodes_in_the_listing_formats(fig81_map):
    """Six nodes from landmark 1, Concave, Convex, Concave x4, in nodes.txt's fprintf format and a
    location.map of int + 6 x 14-byte structs decoding to the same nodes; every leg within the
    listing's own +-25 % of the room's true edges (world/landmarks.py). With the listing's 3.5 s
    convex pivot (82 deg here, convex_turn="listing") leg 1->2 comes out ~66 in against 46."""
    s, out = fig81_map["summary"], fig81_map["dir"]
    assert (s["outcome"], s["reason"]) == ("success", "map closed with 6 nodes")
    m = s["map"]
    assert [n["type"] for n in m] == ["concave", "convex", "concave", "concave", "concave", "concave"]
    assert [n["next"] for n in m] == [1, 2, 3, 4, 5, 0]
    assert [n["previous"] for n in m] == [5, 0, 1, 2, 3, 4]
    text = (out / "nodes.txt").read_text().splitlines()
    assert len(text) == 6 and all(NODES_TXT_LINE.match(line) for line in text)
    blob = (out / "location.map").read_bytes()
    assert len(blob) == 2 + 14 * 6 and blob[:2] == b"\x06\x00"
    nodes = parse_location_map(blob)
    assert nodes_text(6, nodes).splitlines() == text
    assert [(n.type, n.distance_to_next, n.distance_to_previous) for n in nodes] == \
        [(1 if d["type"] == "concave" else 0, d["distance_to_next"], d["distance_to_previous"]) for d in m]
    edges = GROUND_TRUTH["thesis-fig81"]["edges_in"]
    measured = [n["distance_to_next"] for n in m]
    print("leg measured/true in:", list(zip(measured, edges)))
    for i, (got, true) in enumerate(zip(measured, edges)):
        assert 0.75 * true <= got <= 1.25 * true, (i, got, true)


def _start(seed: int) -> tuple[float, float, float]:
    """A random pose inside the L room, clear of its walls (the thesis's "random location")."""
    rng = np.random.default_rng(100 + seed)
    while True:
        x, y = rng.uniform(0.5, 2.93), rng.uniform(0.5, 2.09)
        if not (x < 2.5 and y > 0.92):                           # not in the cut-out corner
            return (round(x, 2), round(y, 2), round(rng.uniform(-180, 180)))


def _navigate(job) -> dict:
    seed, map_path = job
    s = run_inprocess("navigate", "thesis-fig81", seed=seed, until_s=400, start=_start(seed),
                      map_path=map_path, dest=5)
    lock = next((e["side"] for e in s["events"] if e.get("kind") == "edge-lock"), None)
    return {"seed": seed, "outcome": s["outcome"], "nav": s["navigation"], "lock": lock,
            "final": tuple(s["final_pose"][:2])}


@pytest.fixture(scope="module")
def fig81_navigation(fig81_map):
    map_path = str(fig81_map["dir"] / "location.map")
    with ProcessPoolExecutor(max_workers=2) as pool:
        return list(pool.map(_navigate, [(seed, map_path) for seed in range(1, 11)]))


def test_navigation_on_the_robots_own_map_reaches_node_5_from_8_of_10_starts(fig81_map, fig81_navigation):
    """6.3.5 (issue 5 acceptance): ten random starts, DEST=5 (a 0-based location.map index, as the
    listing's current_node), on the map the seed-1 mapping run wrote. Checked by the TRUE final
    position against where the mapping run stood when it recorded node 5. Both edge sides occur;
    after a right-wall lock the map is mirrored and DEST with it, once (navigate_flip="once").
    What fails: a start that localises on the wrong pair of nodes (a spurious corner where edge
    following drifts gives a local map matching another pair within the listing's +-25 %), or
    one that has not localised when the 400 s run ends."""
    node5 = fig81_map["where"][5]
    rows = []
    for r in fig81_navigation:
        off = math.dist(r["final"], node5)
        rows.append((r["seed"], r["lock"], r["nav"].get("localised_at_map_node"),
                     r["nav"].get("reached_map_node"), r["final"], round(off, 2)))
        if r["outcome"] == "success":
            assert r["nav"]["reached_map_node"] == 5, r        # it stops at the node asked for
    print("seed lock localised reached final off_m:", *rows, sep="\n  ")
    truly = [row for row in rows if row[-1] < 0.25]
    assert len(truly) >= 8
    assert {row[1] for row in truly} == {"left", "right"}


# ---- 6.2.2 wander among obstacles (issue 5: ten virtual minutes without a collision)

def _wander(room: str, seed: int) -> dict:
    return run_inprocess("wander", room, seed=seed, until_s=600)


def _to_walls(room, x: float, y: float) -> float:
    """Distance from (x, y) to the nearest wall face (obstacles not counted)."""
    p, best = np.array([x, y]), math.inf
    for w in room.walls:
        a, b = np.array(w.a), np.array(w.b)
        t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
        best = min(best, float(np.linalg.norm(a + t * (b - a) - p)))
    return best


def _wall_gap(room, ob) -> float:
    """Clear width between an obstacle and the nearest wall."""
    points = ob.corners() if ob.shape == "box" else [ob.centre]
    return min(_to_walls(room, x, y) for x, y in points) - (ob.radius if ob.shape == "circle" else 0.0)


def _collisions(summary: dict) -> list[dict]:
    return [e for e in summary["events"] if e.get("kind") == "collision"]


@pytest.fixture(scope="module")
def wanders():
    """600 s wanders, two seeds in each obstacle room, four runs on two cores."""
    jobs = [("obstacles", 1), ("obstacles", 2), ("obstacles-tight", 1), ("obstacles-tight", 2)]
    with ProcessPoolExecutor(max_workers=2) as pool:
        return dict(zip(jobs, pool.map(_wander, *zip(*jobs))))


def test_wander_among_obstacles_ten_minutes_without_a_collision(wanders):
    """`obstacles` (Fig. 75's room as rebuilt: every passage wider than the avoidance's reach,
    or closed). Measured, seeds 1-6: 0 collisions, 87-97 m travelled, the box in the middle
    passed within 0.11 m."""
    for seed in (1, 2):
        s = wanders[("obstacles", seed)]
        assert _collisions(s) == [], (seed, _collisions(s))
        assert s["distance_travelled_m"] > 50, seed                     # it wanders, it does not park


def test_wander_among_obstacles_tight_collides_only_in_the_narrow_wall_passages(wanders):
    """`obstacles-tight` puts each obstacle 0.45-0.66 m from a wall, narrower than the listing's
    Obstacle_Avoidance can hold (600 s, seeds 1-4: 2, 1, 1, 4 collisions): there both side sonars
    are inside their 15 in condition, their weights cancel (it drives straight on), and a box
    corner or the post slips between the front and -60 deg beams; or, with both front sonars
    under 20 in, the listing reverses with no look behind. The sonar board then stalls on the
    contact (echoes inside the 0.9 ms blanking). Every collision is in such a passage."""
    room = load_room("obstacles-tight")
    runs = [wanders[("obstacles-tight", seed)] for seed in (1, 2)]
    collisions = [e for s in runs for e in _collisions(s)]
    print("collisions:", [(round(e["t"], 1), e["with"], e["x"], e["y"]) for e in collisions])
    assert collisions              # the documented limit; if avoidance learns narrow passages, say so here
    assert all(s["distance_travelled_m"] > 10 for s in runs)
    for e in collisions:
        assert e["with"].startswith("obstacle["), e
        ob = room.obstacles[int(e["with"][9:-1])]
        gap = _wall_gap(room, ob)
        assert gap < 0.7, (e, gap)
        assert _to_walls(room, e["x"], e["y"]) < gap, (e, gap)          # in that passage
