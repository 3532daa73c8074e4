"""The fuzzy mission end to end (issue 6): MISSION=fuzzy ROOM=obstacles-tight, the whole robot in process.

A reduced version of `python -m wire.fuzzy_compare`, CLA to the room's target, which lies behind
the cardboard box as seen from the start. What the emulated robot achieves today: with 5.3.5's
rule table as printed it never collides; since a front reading clear of the swept path no longer
holds the forward speed ("path-clear") it leaves the trap 0.45 m in front of the box, gets
through the 0.6 m gap between box and wall and reaches the target, really (world pose) and not
only by odometry, on 9 of seeds 1-10 (a test), among them 2 and 3; seed 1 stops when the sonar board stalls (echo-wait-stalled,
17.4 s: the right-side transducer aims at the room corner hidden behind the box of books, and
the floor and the wall's diffuse scatter, its only echoes, lie 0-2 dB under M(r), so about one
ping in 100-300 there hears nothing). Of seeds 1-10 it reaches on 9 (5/10 with the slow-down
window alone, `--set slowdown=window`); COA on none (it stops in front of the box). With the
table made consistent (each term to its same-centred direction, as 5.3.1's worked example
reads it) it reaches on seed 3; on seed 2 it now touches the box's corner (the diagonal and the
side read 7-8 in, contact, and the slow-down window lets it creep on), which the window alone
(`slowdown=window`) avoids on that seed. The path plot and the fuzzy-set plots must be written.
"""
import json
import math

import pytest

from wire import fuzzy_compare
from world.room import load_room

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
    out = tmp_path_factory.mktemp("fuzzy_mission")
    rows = fuzzy_compare.compare(SEEDS, ("CLA",), ("as-printed",), until_s=UNTIL_S,
                                 out_root=str(out), workers=2)
    return out, rows


def test_room_target_is_behind_an_obstacle():
    assert _behind_an_obstacle(load_room("obstacles-tight"))


def test_cla_with_the_printed_table_never_collides(runs):
    _, rows = runs
    report = fuzzy_compare.table(rows)
    assert [r["seed"] for r in rows] == list(SEEDS)
    assert all(r["collisions"] == 0 for r in rows), report


def test_cla_with_the_printed_table_reaches_the_target_on_8_of_10_seeds(runs):
    """Issue 6 acceptance: reached = mission success, no collision, world pose within 0.25 m."""
    _, rows = runs
    report = fuzzy_compare.table(rows)
    print(report)
    assert sum(r["reached"] for r in rows) >= 8, report
    assert all(r["reached"] and r["final_error_m"] <= 0.25 for r in rows if r["seed"] in (2, 3)), report


def test_cla_with_the_consistent_table_gets_round_the_box(tmp_path):
    rows = fuzzy_compare.compare((3,), ("CLA",), ("consistent",), until_s=160.0,
                                 out_root=str(tmp_path / "path"), workers=1)
    rows += fuzzy_compare.compare((2,), ("CLA",), ("consistent",), until_s=160.0,
                                  out_root=str(tmp_path / "window"), workers=1,
                                  options={"slowdown": "window"})
    report = fuzzy_compare.table(rows)
    assert all(r["reached"] and r["collisions"] == 0 for r in rows), report
    assert all(r["final_error_m"] <= 0.25 for r in rows), report


def test_path_and_fuzzy_set_plots_are_written(runs):
    out, rows = runs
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
    assert fuzzy_compare.parse_options(["corridor_window_deg=15", "front_sensor=left"]) == {
        "corridor_window_deg": 15.0, "front_sensor": "left"}
    with pytest.raises(SystemExit):
        fuzzy_compare.parse_options(["corridor_window_deg"])
