"""The fuzzy mission end to end (issue 6): MISSION=fuzzy in both obstacle rooms, whole robot in process.

A reduced `python -m wire.fuzzy_compare`: CLA with 5.3.5's rule table as printed, seeds 1-10,
150 s, in `obstacles` (target (3.0, 1.8)) and `obstacles-tight` (the old layout, target
(3.1, 2.1)); in both the target lies behind the cardboard box as seen from the start. Measured
with the defaults (detour "side", the free-path speed law): obstacles 10/10 reached,
obstacles-tight 9/10 (seed 4: the sonar board stalls on the rear transducer at 25.8 s), no
collision in either; reached = mission success, no collision, world pose within 0.25 m. The
tests ask for at least 8 of 10 and seeds 2 and 3. With the table made consistent (each term to
its same-centred direction, as 5.3.1's worked example reads it) seeds 2 and 3 reach
obstacles-tight's target too. The path plot and the fuzzy-set plots must be written.
"""
import json
import math

import pytest

from wire import fuzzy_compare
from world.room import load_room

ROOMS = ("obstacles", "obstacles-tight")
SEEDS = tuple(range(1, 11))
UNTIL_S = 150.0


def _behind_an_obstacle(room):
    """Whether the segment start -> target passes through an obstacle's bounding circle."""
    (sx, sy, _), (tx, ty) = room.start, room.target
    for o in room.obstacles:
        cx, cy = o.centre
        r = o.radius if o.shape == "circle" else math.hypot(*o.size) / 2
        dx, dy = tx - sx, ty - sy
        u = max(0.0, min(1.0, ((cx - sx) * dx + (cy - sy) * dy) / (dx * dx + dy * dy)))
        if math.hypot(sx + u * dx - cx, sy + u * dy - cy) < r:
            return True
    return False


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{room: (out dir, rows)}: the 10-seed CLA compare in each room."""
    out = {}
    for room in ROOMS:
        root = tmp_path_factory.mktemp(f"fuzzy_mission_{room}")
        out[room] = root, fuzzy_compare.compare(SEEDS, ("CLA",), ("as-printed",), room=room,
                                                until_s=UNTIL_S, out_root=str(root), workers=2)
    return out


@pytest.mark.parametrize("room", ROOMS)
def test_room_target_is_behind_an_obstacle(room):
    assert _behind_an_obstacle(load_room(room))


@pytest.mark.parametrize("room", ROOMS)
def test_cla_with_the_printed_table_never_collides(runs, room):
    _, rows = runs[room]
    report = fuzzy_compare.table(rows)
    assert [r["seed"] for r in rows] == list(SEEDS)
    assert all(r["target"] == list(load_room(room).target) for r in rows), report
    assert all(r["collisions"] == 0 for r in rows), report


@pytest.mark.parametrize("room", ROOMS)
def test_cla_with_the_printed_table_reaches_the_target_on_8_of_10_seeds(runs, room):
    """Issue 6 acceptance: reached = mission success, no collision, world pose within 0.25 m."""
    _, rows = runs[room]
    report = fuzzy_compare.table(rows)
    print(report)
    assert sum(r["reached"] for r in rows) >= 8, report
    assert all(r["reached"] and r["final_error_m"] <= 0.25 for r in rows if r["seed"] in (2, 3)), report


def test_cla_with_the_consistent_table_gets_round_the_box(tmp_path):
    rows = fuzzy_compare.compare((2, 3), ("CLA",), ("consistent",), room="obstacles-tight",
                                 until_s=UNTIL_S, out_root=str(tmp_path), workers=2)
    report = fuzzy_compare.table(rows)
    assert all(r["reached"] and r["collisions"] == 0 for r in rows), report
    assert all(r["final_error_m"] <= 0.25 for r in rows), report


@pytest.mark.parametrize("room", ROOMS)
def test_path_and_fuzzy_set_plots_are_written(runs, room):
    out, rows = runs[room]
    for r in rows[:3]:
        d = out / f"CLA_as-printed_{r['seed']}"
        assert (d / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        plots = sorted((d / "fuzzy").glob("decision_*.png"))
        assert plots and plots[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        first = json.loads((d / "fuzzy" / "decisions.jsonl").read_text().splitlines()[0])
        assert first["method"] == "CLA" and set(first["angles"]) == {"MOM", "COA", "CLA"}


def test_path_metrics_sum_length_and_heading_changes():
    rows = [(0.0, 0.0, 0.0, 170.0), (0.1, 3.0, 4.0, -170.0), (0.2, 3.0, 4.0, -160.0)]
    length, turning = fuzzy_compare.path_metrics(rows)
    assert length == pytest.approx(5.0) and turning == pytest.approx(30.0)


def test_set_options_become_navigator_params():
    assert fuzzy_compare.parse_options(["detour=off", "keep_off_in=8", "front_sensor=left"]) == {
        "detour": "off", "keep_off_in": 8.0, "front_sensor": "left"}
    with pytest.raises(SystemExit):
        fuzzy_compare.parse_options(["detour"])
