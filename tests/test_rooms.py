"""Room files: every shipped room loads; bad files give one RoomError line naming file, key, problem."""
from __future__ import annotations

import math

import pytest

from world.room import RoomError, load_room, shipped_rooms
from world.world import World

SHIPPED = ["corridor-door", "empty", "light", "obstacles", "obstacles-tight", "thesis-fig50", "thesis-fig81"]
GOOD = """name = "t"
units = "m"
[robot]
start = [1.0, 1.0, 0.0]
[[wall]]
points = [[0, 0], [3, 0], [3, 2], [0, 2]]
closed = true
"""


def test_shipped_rooms_all_load_and_build_a_world():
    assert shipped_rooms() == SHIPPED
    for name in SHIPPED:
        room = load_room(name)
        assert room.name == name and room.walls
        w = World(room, seed=1)
        assert w.pose()[:2] == pytest.approx(room.start[:2])
        assert room.to_dict()["bounds"] == list(room.bounds)


def edge_lengths_in(room) -> list[float]:
    return [round(math.dist(w.a, w.b) / 0.0254, 3) for w in room.walls]


def test_thesis_fig81_room_matches_its_reconstruction():
    room = load_room("thesis-fig81")
    # edges from landmark 6 clockwise: 6-1, 1-2, 2-3, 3-4, 4-5, 5-6 (rooms/README.md)
    assert edge_lengths_in(room) == [56, 79, 46, 56, 102, 135]
    assert room.start == pytest.approx((18 * 0.0254, 16 * 0.0254, 90.0))


def test_thesis_fig50_room_matches_its_reconstruction():
    room = load_room("thesis-fig50")
    assert edge_lengths_in(room) == [45, 50, 48, 42, 93, 92]


def test_path_or_name(tmp_path):
    f = tmp_path / "r.toml"
    f.write_text(GOOD)
    assert load_room(str(f)).bounds == (0, 0, 3, 2)


def test_inches_are_converted(tmp_path):
    f = tmp_path / "r.toml"
    f.write_text(GOOD.replace('units = "m"', 'units = "in"').replace("[1.0, 1.0, 0.0]", "[20, 20, 45]")
                 .replace("[3, 0], [3, 2], [0, 2]", "[100, 0], [100, 50], [0, 50]"))
    room = load_room(str(f))
    assert room.bounds == pytest.approx((0, 0, 2.54, 1.27))
    assert room.start == pytest.approx((0.508, 0.508, 45.0))


@pytest.mark.parametrize("change, key, what", [
    (("closed = true", "closed = true\nmaterial = \"glass\""), "wall[0].material", "unknown material"),
    (("units = \"m\"", "units = \"cm\""), "units", "must be"),
    (("[1.0, 1.0, 0.0]", "[1.0, 1.0]"), "robot.start", "must be [x, y, heading_deg]"),
    (("[1.0, 1.0, 0.0]", "[0.05, 1.0, 0.0]"), "robot.start", "overlaps wall[0]"),
    (("[1.0, 1.0, 0.0]", "[4.0, 1.0, 0.0]"), "robot.start", "is not on the floor"),
    (("[[wall]]", "[[obstacle]]\nshape = \"box\"\ncentre = [1, 1]\nsize = [0.8, 0.8]\n[[wall]]"),
     "robot.start", "inside obstacle[0]"),
    (("[[wall]]", "[[wall]]\npoints = [[0.8, 0.8], [1.2, 0.8], [1.2, 1.2], [0.8, 1.2]]\nclosed = true\n[[wall]]"),
     "robot.start", "is not on the floor"),                            # inside a closed pillar
    (("[[0, 0], [3, 0]", "[[0, 0], [0, 0]"), "wall[0].points[1]", "zero-length"),
    (("closed = true", "closed = true\ncolour = 1"), "wall[0].colour", "unknown key"),
    (("[[wall]]", "[[obstacle]]\nshape = \"star\"\ncentre = [2, 1]\n[[wall]]"), "obstacle[0].shape",
     "unknown shape"),
    (("[[wall]]", "[[obstacle]]\nshape = \"circle\"\ncentre = [2, 1]\n[[wall]]"), "obstacle[0].radius",
     "missing"),
    (("[[wall]]", "[[torch]]\nat = 1.0\nside = \"up\"\n[[wall]]"), "torch[0].side", "must be"),
    (("[[wall]]", "[[light]]\nposition = [1, \"a\"]\n[[wall]]"), "light[0].position", "finite number"),
])
def test_bad_files_name_file_key_and_problem(tmp_path, change, key, what):
    f = tmp_path / "bad.toml"
    f.write_text(GOOD.replace(*change))
    with pytest.raises(RoomError) as exc:
        load_room(str(f))
    msg = str(exc.value)
    assert msg.startswith(f"{f}: {key}: ") and what in msg and "\n" not in msg


def test_missing_wall_and_bad_toml(tmp_path):
    f = tmp_path / "nowall.toml"
    f.write_text('name = "x"\n[robot]\nstart = [0, 0, 0]\n')
    with pytest.raises(RoomError, match=r"nowall.toml: wall: missing"):
        load_room(str(f))
    g = tmp_path / "broken.toml"
    g.write_text("name = \n")
    with pytest.raises(RoomError, match=r"broken.toml: \(file\): not valid TOML"):
        load_room(str(g))


def test_unknown_room_name():
    with pytest.raises(RoomError, match=r"no-such-room: ROOM: not a shipped room \(corridor-door"):
        load_room("no-such-room")


def test_a_wall_or_obstacle_without_a_material_is_rough_as_the_thesiss_walls(tmp_path):
    """INTERFACES §3: rough (painted plaster) is the default; smooth only when asked."""
    from world.room import load_room
    f = tmp_path / "plain.toml"
    f.write_text('name = "plain"\n[robot]\nstart = [1.0, 1.0, 0.0]\n[[wall]]\npoints = [[0, 0], [3, 0], [3, 2], [0, 2]]\n'
                 'closed = true\n[[wall]]\npoints = [[2, 0], [2, 1]]\nmaterial = "smooth"\n'
                 '[[obstacle]]\nshape = "circle"\ncentre = [1.5, 1.5]\nradius = 0.1\n')
    room = load_room(str(f))
    assert [w.material for w in room.walls] == ["rough"] * 4 + ["smooth"]     # faces
    assert room.obstacles[0].material == "rough"
