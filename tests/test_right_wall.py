"""Follow_Right_Wall's last rule: the mirrored reading (default) against the printed one (issue 13).

tests/long_wall.toml's top wall on the robot's RIGHT (heading -x, 2 deg away from the wall, centre
18 in from it). With the mirrored rule (distance[1]) the robot steers back and holds the wall;
with the printed rule (distance[7], the left diagonal, which looks into the open room) the
12-16 in band's steer-back is undone, the robot drifts out and Detect_Convex_Corner_Or_Door takes
the middle of the wall for a convex corner (controller/behaviours/follow_right_wall.py).
"""
from __future__ import annotations

from pathlib import Path

import pytest

from wire.inproc import run_inprocess

ROOM = str(Path(__file__).with_name("long_wall.toml"))
INCH = 0.0254
START = (9.2, 3.0 - 18 * INCH, 182.0)         # wall on the right, turned 2 deg away from it


def run(policy: str | None) -> dict:
    extra = {"right_wall_last_rule": policy} if policy else {}
    s = run_inprocess("edge", ROOM, seed=1, until_s=50, start=START, extra=extra)
    rows = [r for r in s["trajectory"] if r[4] == "follow_right_wall"]
    return {"side_in": [(3.0 - r[2]) / INCH for r in rows],
            "locks": [e["side"] for e in s["events"] if e["kind"] == "edge-lock"],
            "landmarks": [e["type"] for e in s["events"] if e["kind"] == "landmark"],
            "policy": [e for e in s["events"] if e["kind"] == "policy"]}


@pytest.fixture(scope="module")
def mirrored():
    return run(None)


def test_mirrored_rule_holds_the_right_wall(mirrored):
    assert mirrored["locks"] == ["right"]
    assert len(mirrored["side_in"]) > 400                      # followed for 40 s and more
    assert max(mirrored["side_in"]) < 20.5                     # recorded: 17.5-18.8 in
    assert mirrored["landmarks"] == []                         # no convex corner in mid-wall
    assert mirrored["policy"] and all(e["value"] == "mirrored" for e in mirrored["policy"])


def test_printed_rule_drifts_off_into_a_false_convex_corner():
    printed = run("listing")
    assert printed["locks"] == ["right"]
    assert max(printed["side_in"]) > 22.0                      # recorded: out to 27 in
    assert "convex" in printed["landmarks"]                    # mid-wall, 10 m from any corner
    assert printed["policy"][0]["name"] == "right_wall_last_rule"
    assert printed["policy"][0]["value"] == "listing"
