"""One validation layer for every input, before any process starts (issue 12, items 1, 6, 7).

Hypothesis generates malformed `make sim` variables, room files, fault files and location.map
images; each must be refused with one line (ConfigError / RoomError / MapError naming the
variable or the file and key, and the accepted range), never a traceback, and every input that is
accepted must be usable (finite, in range). The validators run in process for speed; a handful of
cases go end to end through `python -m wire.sim` and `make sim` (exit 2, one stderr line, nothing
started).
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controller.blackboard import Node
from controller.mapfile import (DISTANCE_LIMIT_IN, MAX_NODES, MapError, location_map_bytes,
                                parse_location_map)
from wire.config import (COORD_LIMIT_M, SEED_MAX, SPEED_MAX, SPEED_MIN, UNTIL_MAX_S, UNTIL_MIN_S,
                         ConfigError, from_variables)
from wire.faults import load_faults
from wire.sim import VARIABLES, BadInput, parse_argv
from world.room import (ROOM_SIZE_MAX_M, SIZE_MIN_M, RoomError, load_room)

ROOT = Path(__file__).resolve().parents[1]
# derandomized: `make test` draws the same examples every time (a property that fails, fails always);
# no example database is written into the tree
COMMON = dict(deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
FAST = settings(max_examples=60, **COMMON)
ONE = settings(max_examples=25, **COMMON)
MANY = settings(max_examples=200, **COMMON)


def one_line(exc) -> str:
    msg = str(exc)
    assert msg and "\n" not in msg and "Traceback" not in msg
    return msg


# ------------------------------------------------------------------------- TOML for the tests
def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)                  # ASCII text only below: JSON's escapes are TOML's
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"


def toml_doc(doc: dict) -> str:
    """Top-level scalars, then [tables], then [[arrays of tables]] (enough for rooms and faults)."""
    lines = [f"{k} = {toml_value(v)}" for k, v in doc.items()
             if not isinstance(v, dict) and not (isinstance(v, list) and v and all(isinstance(t, dict) for t in v))]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines += [f"[{k}]"] + [f"{kk} = {toml_value(x)}" for kk, x in v.items()]
        elif isinstance(v, list) and v and all(isinstance(t, dict) for t in v):
            for t in v:
                lines += [f"[[{k}]]"] + [f"{kk} = {toml_value(x)}" for kk, x in t.items()]
    return "\n".join(lines) + "\n"


def replaced(doc, path, value):
    doc = json.loads(json.dumps(doc))
    where = doc
    for p in path[:-1]:
        where = where[p]
    where[path[-1]] = value
    return doc


# Values that no number of a room or fault file may be: not finite, beyond any float, absurd,
# or of the wrong TOML type.
POISON = st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 10**400, -(10**400),
                          "1", [1, 2], {"a": 1}, True])


# ---------------------------------------------------------------------------------- variables
NUMERIC = {"SEED": f"0..{SEED_MAX}", "UNTIL": f"[{UNTIL_MIN_S:g}, {UNTIL_MAX_S:g}]",
           "SPEED": f"[{SPEED_MIN:g}, {SPEED_MAX:g}]", "DEST": f"0..{MAX_NODES - 1}",
           "START": f"[-{COORD_LIMIT_M:g}, {COORD_LIMIT_M:g}]", "TARGET": f"[-{COORD_LIMIT_M:g}, {COORD_LIMIT_M:g}]"}


def bad_scalar(var: str):
    """Text that parses as a number, or nearly, and is unusable for `var`."""
    special = st.sampled_from(["nan", "NaN", "inf", "-inf", "+inf", "1e400", "-1e400", "1e-300"])
    if var == "SEED":
        return st.one_of(st.integers(max_value=-1).map(str), st.integers(min_value=SEED_MAX + 1).map(str),
                         special, st.floats(allow_nan=False).map(repr))
    if var == "DEST":
        return st.one_of(st.integers(max_value=-1).map(str), st.integers(min_value=MAX_NODES).map(str),
                         special, st.just("2.5"))
    if var == "UNTIL":
        return st.one_of(special, st.floats(max_value=UNTIL_MIN_S, exclude_max=True).map(repr),
                         st.floats(min_value=UNTIL_MAX_S, exclude_min=True).map(repr))
    if var == "SPEED":
        return st.one_of(special, st.floats(max_value=-1e-9).map(repr),
                         st.floats(min_value=0, max_value=SPEED_MIN, exclude_min=True, exclude_max=True).map(repr),
                         st.floats(min_value=SPEED_MAX, exclude_min=True).map(repr))
    raise KeyError(var)


@FAST
@given(var=st.sampled_from(["SEED", "UNTIL", "SPEED", "DEST"]), data=st.data())
def test_a_number_that_parses_but_is_unusable_names_the_variable_and_its_range(var, data):
    text = data.draw(bad_scalar(var))
    with pytest.raises(ConfigError) as exc:
        from_variables({var: text})
    msg = one_line(exc.value)
    assert msg.startswith(f"{var}=") and NUMERIC[var] in msg


@FAST
@given(var=st.sampled_from(["START", "TARGET"]), data=st.data())
def test_a_coordinate_that_is_not_finite_or_absurd_is_refused(var, data):
    good = data.draw(st.lists(st.floats(-10, 10), min_size=3 if var == "START" else 2,
                              max_size=3 if var == "START" else 2))
    i = data.draw(st.integers(0, len(good) - 1))
    bad = data.draw(st.one_of(st.sampled_from(["nan", "inf", "-inf", "1e300", "1e400", "x", ""]),
                              st.floats(min_value=COORD_LIMIT_M, exclude_min=True).map(repr)))
    parts = [repr(v) for v in good]
    parts[i] = bad
    with pytest.raises(ConfigError) as exc:
        from_variables({var: ",".join(parts)})
    msg = one_line(exc.value)
    assert msg.startswith(f"{var}=") and ("x,y" in msg)


@FAST
@given(seed=st.integers(0, SEED_MAX), until=st.floats(UNTIL_MIN_S, UNTIL_MAX_S),
       speed=st.one_of(st.just(0.0), st.floats(SPEED_MIN, SPEED_MAX)),
       start=st.tuples(st.floats(-COORD_LIMIT_M, COORD_LIMIT_M), st.floats(-COORD_LIMIT_M, COORD_LIMIT_M),
                       st.floats(-360, 360)),
       dest=st.integers(0, MAX_NODES - 1))
def test_every_value_in_range_is_accepted_unchanged(seed, until, speed, start, dest):
    cfg = from_variables({"SEED": str(seed), "UNTIL": repr(until), "SPEED": repr(speed),
                          "START": ",".join(map(repr, start)), "DEST": str(dest)})
    assert (cfg.seed, cfg.until_s, cfg.speed, cfg.start, cfg.dest) == (seed, until, speed, start, dest)


@MANY
@given(values=st.dictionaries(st.sampled_from([v for v in VARIABLES if v not in ("ROOM", "OUT", "OVERWRITE")]),
                              st.text(max_size=30)))
def test_any_text_in_any_variable_is_a_config_or_one_line(values):
    try:
        cfg = from_variables(values)
    except ConfigError as exc:
        one_line(exc)
        return
    assert math.isfinite(cfg.limit_s) and 0 < cfg.limit_s <= UNTIL_MAX_S
    assert cfg.speed == 0 or SPEED_MIN <= cfg.speed <= SPEED_MAX
    assert 0 <= cfg.seed <= SEED_MAX


@FAST
@given(argv=st.lists(st.text(max_size=20), max_size=4))
def test_any_argv_is_variables_or_one_line_naming_the_known_ones(argv):
    try:
        parse_argv(argv)
    except BadInput as exc:
        msg = one_line(exc)
        assert ", ".join(VARIABLES) in msg


def test_a_misspelt_variable_is_refused_with_the_nearest_and_the_known_ones():
    with pytest.raises(BadInput) as exc:
        parse_argv(["UNTILL=5"])
    msg = one_line(exc.value)
    assert msg.startswith("UNTILL: unknown variable (did you mean UNTIL?)")
    assert all(v in msg for v in VARIABLES)


# ------------------------------------------------------------------------------------ PARAMS
FUZZY_POLICIES = ("cla_hold", "detour", "final_approach_m", "front_sensor", "fuzzy_rules", "keep_off_in",
                  "max_plots", "near_shapes", "path_half_width_m", "plot_every", "sonar_stale_s",
                  "target_radius_m")


def fuzzy_navigator(params: dict):
    from controller.blackboard import Blackboard
    from controller.behaviours.fuzzy_navigator import FuzzyNavigator
    return FuzzyNavigator(Blackboard(), {"target": (1.0, 1.0), "start": (0.0, 0.0, 0.0), **params},
                          None, lambda: 0)


@pytest.mark.parametrize("text,words", [
    ("fuzzy_rules=foo", "fuzzy_rules='foo': must be one of as-printed, consistent, example"),
    ("near_shapes=x", "near_shapes='x': must be one of 5.3.5, 5.3.2"),
    ("convex_turn=bogus", "convex_turn='bogus': must be one of text, listing"),
    ("acceleration=0", "acceleration='0': must be an integer in 1..255"),
    ("acceleration=foo", "acceleration='foo': must be an integer in 1..255"),
    ("plot_every=0", "plot_every='0': must be an integer in 1..1000000"),
    ("max_plots=-1", "max_plots='-1': must be an integer in 0..100000"),
    ("keep_off_in=-5", "keep_off_in='-5': must be a finite number in [0, 255]"),
    ("sonar_stale_s=1e300", "sonar_stale_s='1e300': must be a finite number in [0.001, 1e+06]"),
    ("target_radius_m=0", "target_radius_m='0': must be a finite number in [0.001, 100]"),
])
def test_a_policy_value_the_controller_cannot_use_is_refused_with_what_it_takes(text, words):
    with pytest.raises(ConfigError) as exc:
        from_variables({"PARAMS": text})
    assert words in one_line(exc.value)


@MANY
@given(values=st.dictionaries(st.sampled_from(FUZZY_POLICIES),
                              st.one_of(st.text(max_size=12), st.floats(), st.integers(-10**6, 10**6)),
                              min_size=1))
def test_every_policy_value_accepted_is_one_the_controller_can_use(values):
    text = ",".join(f"{k}={v}" for k, v in values.items())
    try:
        params = from_variables({"PARAMS": text}).extra
    except ConfigError as exc:
        one_line(exc)
        return
    nav = fuzzy_navigator(params)                # raised KeyError / ValueError after the start
    assert nav.stale_ns > 0 and nav.radius > 0 and nav.plot_every >= 1 and nav.max_plots >= 0
    assert all(math.isfinite(x) and x >= 0 for x in (nav.hold, nav.keep_off, nav.path_half_width,
                                                     nav.final_approach))


# --------------------------------------------------------------------------------- room files
ROOM = {
    "name": "t", "units": "m",
    "robot": {"start": [1.0, 1.0, 0.0]},
    "wall": [{"points": [[0, 0], [3, 0], [3, 2], [0, 2]], "closed": True}],
    "obstacle": [{"shape": "circle", "centre": [2.2, 1.0], "radius": 0.2},
                 {"shape": "box", "centre": [2.2, 0.4], "size": [0.3, 0.2], "angle": 10.0}],
    "light": [{"position": [2.8, 1.8], "intensity": 1.0}],
    "torch": [{"at": 1.0, "duration": 2.0, "side": "left"}],
    "target": {"position": [2.5, 1.5]},
}
# every number of ROOM: (path into the document, the key the error must name)
ROOM_NUMBERS = ([(("robot", "start", i), "robot.start") for i in range(3)]
                + [(("wall", 0, "points", i, j), f"wall[0].points[{i}]") for i in range(4) for j in range(2)]
                + [(("obstacle", 0, "centre", j), "obstacle[0].centre") for j in range(2)]
                + [(("obstacle", 0, "radius"), "obstacle[0].radius"), (("obstacle", 1, "angle"), "obstacle[1].angle")]
                + [(("obstacle", 1, k, j), f"obstacle[1].{k}") for k in ("centre", "size") for j in range(2)]
                + [(("light", 0, "position", j), "light[0].position") for j in range(2)]
                + [(("light", 0, "intensity"), "light[0].intensity"), (("torch", 0, "at"), "torch[0].at"),
                   (("torch", 0, "duration"), "torch[0].duration")]
                + [(("target", "position", j), "target.position") for j in range(2)])


def write_room(tmp_path, doc) -> Path:
    f = tmp_path / "room.toml"
    f.write_text(toml_doc(doc) if isinstance(doc, dict) else doc)
    return f


def test_the_base_room_of_these_tests_loads(tmp_path):
    room = load_room(str(write_room(tmp_path, ROOM)))
    assert len(room.obstacles) == 2 and room.bounds == (0, 0, 3, 2)


@FAST
@given(leaf=st.sampled_from(ROOM_NUMBERS), bad=POISON)
def test_a_room_number_that_is_not_a_usable_number_names_file_and_key(tmp_path, leaf, bad):
    path, key = leaf
    f = write_room(tmp_path, replaced(ROOM, path, bad))
    with pytest.raises(RoomError) as exc:
        load_room(str(f))
    assert one_line(exc.value).startswith(f"{f}: {key}: ")


@FAST
@given(which=st.sampled_from([(("obstacle", 0, "radius"), "obstacle[0].radius"),
                              (("obstacle", 1, "size", 0), "obstacle[1].size"),
                              (("obstacle", 1, "size", 1), "obstacle[1].size")]),
       size=st.one_of(st.floats(max_value=SIZE_MIN_M, exclude_max=True, allow_nan=False),
                      st.floats(min_value=ROOM_SIZE_MAX_M, exclude_min=True)))
def test_a_degenerate_or_huge_shape_is_refused_with_the_accepted_sizes(tmp_path, which, size):
    path, key = which
    f = write_room(tmp_path, replaced(ROOM, path, size))
    with pytest.raises(RoomError) as exc:
        load_room(str(f))
    msg = one_line(exc.value)
    assert msg.startswith(f"{f}: {key}: must be a finite number in [{SIZE_MIN_M:g}, {ROOM_SIZE_MAX_M:g}] m")


@FAST
@given(gap=st.floats(0, SIZE_MIN_M, exclude_max=True), i=st.integers(1, 3))
def test_a_wall_face_shorter_than_a_millimetre_is_refused(tmp_path, gap, i):
    doc = json.loads(json.dumps(ROOM))
    pts = doc["wall"][0]["points"]
    pts[i] = [pts[i - 1][0] + gap, pts[i - 1][1]]
    f = write_room(tmp_path, doc)
    with pytest.raises(RoomError) as exc:
        load_room(str(f))
    assert one_line(exc.value).startswith(f"{f}: wall[0].points[{i}]: ")


@FAST
@given(w=st.floats(ROOM_SIZE_MAX_M, 2 * COORD_LIMIT_M, exclude_min=True), units=st.sampled_from(["m", "in"]))
def test_a_room_larger_than_a_building_is_refused(tmp_path, w, units):
    scale = 0.0254 if units == "in" else 1.0
    doc = replaced(ROOM, ("units",), units)
    doc["wall"][0]["points"] = [[0, 0], [w / scale / 2, 0], [w / scale / 2, 2 / scale], [0, 2 / scale]]
    doc["wall"].append({"points": [[-w / scale / 2, 0], [-w / scale / 2, 1 / scale]]})
    f = write_room(tmp_path, doc)
    with pytest.raises(RoomError) as exc:
        load_room(str(f))
    assert one_line(exc.value).startswith(f"{f}: wall")


@FAST
@given(w=st.floats(0.5, ROOM_SIZE_MAX_M), d=st.floats(0.5, ROOM_SIZE_MAX_M))
def test_any_box_room_up_to_a_building_loads(tmp_path, w, d):
    doc = {"name": "box", "robot": {"start": [w / 2, d / 2, 0.0]},
           "wall": [{"points": [[0, 0], [w, 0], [w, d], [0, d]], "closed": True}]}
    room = load_room(str(write_room(tmp_path, doc)))
    assert room.bounds == (0, 0, w, d)


@FAST
@given(blob=st.binary(max_size=200))
def test_any_bytes_as_a_room_file_are_a_room_or_one_line(tmp_path, blob):
    f = tmp_path / "room.toml"
    f.write_bytes(blob)
    try:
        room = load_room(str(f))
    except RoomError as exc:
        assert one_line(exc).startswith(f"{f}: ")
        return
    xs = [v for w in room.walls for p in (w.a, w.b) for v in p]
    assert all(math.isfinite(v) and abs(v) <= COORD_LIMIT_M for v in xs)


@ONE
@given(prefix=st.binary(max_size=20), bad=st.sampled_from([b"\xff", b"\xfe\xff", b"\xc3\x28", b"\xed\xa0\x80"]))
def test_a_room_file_that_is_not_utf8_names_the_file(tmp_path, prefix, bad):
    f = tmp_path / "room.toml"
    f.write_bytes(prefix.replace(b"\n", b" ") + bad + toml_doc(ROOM).encode())
    with pytest.raises(RoomError) as exc:
        load_room(str(f))
    msg = one_line(exc.value)
    assert msg.startswith(f"{f}: (file): ") and ("UTF-8" in msg or "TOML" in msg)


@ONE
@given(key=st.sampled_from(["wall", "obstacle", "light", "torch", "robot", "target", "name", "units"]),
       bad=st.sampled_from([[1, 2], 5, "x", [[1]], {"a": 1}, True, [{"a": 1}]]))
def test_a_section_of_the_wrong_toml_type_names_it(tmp_path, key, bad):
    if key == "name" and bad == "x":                 # any string is a name
        bad = ["x"]
    f = tmp_path / "room.toml"
    f.write_text(f"{key} = {toml_value(bad)}\n" + toml_doc({k: v for k, v in ROOM.items() if k != key}))
    with pytest.raises(RoomError) as exc:
        load_room(str(f))
    assert one_line(exc.value).startswith(f"{f}: {key}")


# -------------------------------------------------------------------------------- fault files
FAULTS = [
    ({"id": "g", "wire": "isa-bus", "kind": "glitch", "rate": 0.1, "start": 1.0, "duration": 2.0},
     ["rate", "start", "duration"]),
    ({"id": "s", "wire": "isa-bus", "kind": "stuck-bit", "bit": 3, "value": 1, "start": 0.5}, ["bit", "value", "start"]),
    ({"id": "b", "wire": "sonar-serial", "kind": "burst", "rate": 0.01, "length": 3}, ["rate", "length"]),
    ({"id": "h", "wire": "sonar-echo", "kind": "ghost", "rate": 0.2, "range_m": 0.5}, ["rate", "range_m"]),
    ({"id": "d", "wire": "sonar-serial", "kind": "baud-drift", "percent": 3.0, "duration": 1.0},
     ["percent", "duration"]),
]


def write_faults(tmp_path, text: str) -> Path:
    f = tmp_path / "faults.toml"
    f.write_text(text)
    return f


def test_the_base_faults_of_these_tests_load(tmp_path):
    f = write_faults(tmp_path, toml_doc({"fault": [t for t, _ in FAULTS]}))
    assert [x.id for x in load_faults(f)] == ["g", "s", "b", "h", "d"]


@FAST
@given(which=st.sampled_from(FAULTS), data=st.data(), bad=POISON)
def test_a_fault_number_that_is_not_usable_names_file_fault_and_key(tmp_path, which, data, bad):
    table, keys = which
    key = data.draw(st.sampled_from(keys))
    f = write_faults(tmp_path, toml_doc({"fault": [dict(table, **{key: bad})]}))
    with pytest.raises(ConfigError) as exc:
        load_faults(f)
    msg = one_line(exc.value)
    assert msg.startswith(f"{f}: fault[0]: ") and f"`{key}`" in msg


@ONE
@given(bad=st.sampled_from(["[1, 2]", "5", '"x"', "[[1]]", "true", "{a = 1}", "[]"]))
def test_a_fault_entry_of_the_wrong_toml_type_is_one_line(tmp_path, bad):
    f = write_faults(tmp_path, f"fault = {bad}\n")
    with pytest.raises(ConfigError) as exc:
        load_faults(f)
    assert one_line(exc.value).startswith(f"{f}: ")


@FAST
@given(blob=st.binary(max_size=200))
def test_any_bytes_as_a_fault_file_are_faults_or_one_line(tmp_path, blob):
    f = tmp_path / "faults.toml"
    f.write_bytes(blob)
    try:
        faults = load_faults(f)
    except ConfigError as exc:
        assert one_line(exc).startswith(f"{f}: ")
        return
    assert all(math.isfinite(x.start) for x in faults)


@ONE
@given(bad=st.sampled_from([b"\xff", b"\xc3\x28", b"\xed\xa0\x80"]))
def test_a_fault_file_that_is_not_utf8_names_the_file(tmp_path, bad):
    f = tmp_path / "faults.toml"
    f.write_bytes(bad + toml_doc({"fault": [FAULTS[0][0]]}).encode())
    with pytest.raises(ConfigError) as exc:
        load_faults(f)
    assert "UTF-8" in one_line(exc.value)


# ---------------------------------------------------------------------------------- map files
@st.composite
def maps(draw) -> list[Node]:
    """A closed map as Mapping writes it: a ring of 1..MAX_NODES nodes, distances in range."""
    n = draw(st.integers(1, MAX_NODES))
    dist = st.integers(0, DISTANCE_LIMIT_IN)
    return [Node(draw(st.integers(0, 2)), (i + 1) % n, draw(dist), (i - 1) % n, draw(dist)) for i in range(n)]


@FAST
@given(nodes=maps())
def test_every_closed_map_reads_back_as_written(nodes):
    assert parse_location_map(location_map_bytes(len(nodes), nodes)) == nodes


@FAST
@given(nodes=maps(), cut=st.integers(1, 14), extra=st.binary(min_size=1, max_size=14))
def test_a_truncated_or_padded_map_is_refused(nodes, cut, extra):
    blob = location_map_bytes(len(nodes), nodes)
    for bad in (blob[:-cut], blob + extra):
        with pytest.raises(MapError) as exc:
            parse_location_map(bad)
        assert one_line(exc.value).startswith("location.map: ")


@FAST
@given(nodes=maps(), data=st.data())
def test_a_map_node_out_of_range_is_refused_naming_it(nodes, data):
    i = data.draw(st.integers(0, len(nodes) - 1))
    field = data.draw(st.sampled_from(["type", "next", "previous", "distance_to_next", "distance_to_previous"]))
    n = len(nodes)
    bad = {"type": st.one_of(st.integers(-32768, -1), st.integers(3, 32767)),
           "next": st.one_of(st.integers(-32768, -1), st.integers(n, 32767)),
           "previous": st.one_of(st.integers(-32768, -1), st.integers(n, 32767)),
           "distance_to_next": st.integers(DISTANCE_LIMIT_IN + 1, 2**32 - DISTANCE_LIMIT_IN - 1),
           "distance_to_previous": st.integers(DISTANCE_LIMIT_IN + 1, 2**32 - DISTANCE_LIMIT_IN - 1)}[field]
    setattr(nodes[i], field, data.draw(bad))
    with pytest.raises(MapError) as exc:
        parse_location_map(location_map_bytes(n, nodes))
    msg = one_line(exc.value)
    assert msg.startswith(f"location.map: node {i}: {field} ")


@MANY
@given(blob=st.binary(max_size=2 + 14 * 8))
def test_any_bytes_as_a_map_are_a_usable_map_or_one_line(blob):
    try:
        nodes = parse_location_map(blob)
    except MapError as exc:
        assert one_line(exc).startswith("location.map: ")
        return
    n = len(nodes)
    assert 1 <= n <= MAX_NODES
    assert all(0 <= x.type <= 2 and 0 <= x.next < n and 0 <= x.previous < n for x in nodes)


def test_the_listings_wrapped_small_negative_distance_is_kept():
    # unsigned long arithmetic (distance - 32) & 0xFFFFFFFF: %ld prints -5
    nodes = [Node(2, 1, 2**32 - 5, 1, 40), Node(0, 0, 40, 0, 2**32 - 5)]
    assert parse_location_map(location_map_bytes(2, nodes)) == nodes


# ------------------------------------------------------------------------------- end to end
def sim(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "wire.sim", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize("args,words", [
    (["UNTIL=nan"], "UNTIL='nan': must be a finite number in [0.001, 1e+06]"),
    (["SEED=-1"], "SEED='-1': must be an integer in 0..4294967295"),
    (["SPEED=1e-300"], "SPEED='1e-300': must be 0 (as fast as possible) or a factor"),
    (["START=1e300,0,0"], "START='1e300,0,0': x must be a finite number in [-1000, 1000]"),
    (["UNTILL=5"], "UNTILL: unknown variable (did you mean UNTIL?); known: MISSION, ROOM"),
    (["ROOM={room}"], "wall[0].points[1]: must be a finite number"),
    (["FAULTS={faults}"], "fault[0]: must be a table"),
    (["MISSION=navigate", "MAP={map}"], "MAP="),
    (["MISSION=fuzzy", "ROOM=obstacles", "PARAMS=fuzzy_rules=foo"], "PARAMS: fuzzy_rules='foo': must be one of"),
    (["MISSION=fuzzy", "ROOM=obstacles", "TARGET=50,50"], "TARGET=50,50: the point (50.000, 50.000) is not on the floor"),
    (["MISSION=fuzzy", "ROOM=obstacles", "TARGET=2.1,1.25"], "TARGET=2.1,1.25: the point (2.100, 1.250) is inside obstacle[0]"),
])
def test_bad_input_end_to_end_is_exit_2_one_line_and_nothing_started(tmp_path, args, words):
    room = tmp_path / "room.toml"
    room.write_text(toml_doc(replaced(ROOM, ("wall", 0, "points", 1, 0), math.nan)))
    (tmp_path / "faults.toml").write_text("fault = [1, 2]\n")
    (tmp_path / "location.map").write_bytes(location_map_bytes(2, [Node(0, 1, 50, 7, 50), Node(0, 0, 50, 0, 50)]))
    args = [a.format(room=room, faults=tmp_path / "faults.toml", map=tmp_path / "location.map") for a in args]
    r = sim(*args, f"OUT={tmp_path / 'run'}")
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and words in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "run").exists()


def test_make_sim_refuses_a_misspelt_variable_and_says_the_programs_status(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MAKELEVEL", "MFLAGS")}
    r = subprocess.run(["make", "-s", "sim", "UNTILL=5", f"OUT={tmp_path / 'run'}"], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2                                   # make's own status for any failure
    assert "sim: UNTILL: unknown variable (did you mean UNTIL?)" in r.stderr
    assert r.stdout.strip().splitlines()[-1] == "exit status 2"
    assert not (tmp_path / "run").exists()
