"""The fast acoustics (culled faces, sparse face pairs, boxed occlusion) against the reference.

Both models get the same seed and the same stream of pings at random free poses, in every shipped
room and in generated rooms of 40 and 400 faces (a furnished hall; a box cut into many collinear
faces, where everything is in range); every ping's echo delays must be the same integers, which
also holds the noise generators to the same draws in the same order. Each kind of path is also
compared after the keep test of `echoes`, so a difference names the kind that made it.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from wire.bench_acoustics import dense_toml, hall_toml, load_text, random_pings
from world.room import load_room, shipped_rooms
from world.sonar import ReferenceAcoustics, SonarAcoustics, threshold_db
from world.world import make_config

KINDS = ("_plane", "_corner", "_edges", "_cylinders", "_wall_cylinders", "_diffuse",
         "_wall_wall_cylinders", "_floor")


def kept(ac, kind: str, sensors) -> list[tuple]:
    """The kind's candidates that pass the level part of echoes' keep test, in order."""
    n = len(sensors)
    pos = np.array([[s[1], s[2]] for s in sensors], dtype=float)
    face = np.array([[math.cos(s[3]), math.sin(s[3])] for s in sensors], dtype=float)
    ti, ri = (x.ravel() for x in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    out = []
    sigma = ac.cfg["sonar_amp_sigma_db"]
    for code, path, level, legs in getattr(ac, kind)(pos[ti], face[ti], pos[ri], face[ri], ri + n * ti):
        keep = level > threshold_db(path / 2) - 5 * sigma - 1.0
        out.append((code[keep].tolist(), path[keep].tolist(), level[keep].tolist(),
                    [(a[keep].tolist(), b[keep].tolist()) for a, b in legs]))
    return [g for g in out if g[0]]


def compare(room, pings: int, seed: int = 1, by_kind: bool = True, culled_only: bool = False) -> int:
    cfg = make_config(None)
    ref, fast = ReferenceAcoustics(room, cfg, seed), SonarAcoustics(room, cfg, seed)
    if culled_only:                      # the culled code even where few faces choose the dense
        fast.dense_max = {}
    heard = 0
    for i, sensors in enumerate(random_pings(room, pings, seed)):
        if by_kind:
            for kind in KINDS:
                assert kept(fast, kind, sensors) == kept(ref, kind, sensors), (room.name, i, kind)
        got, want = fast.echoes(sensors), ref.echoes(sensors)
        assert got == want, (room.name, i, sensors)
        heard += sum(len(e) for e in want)
    return heard


@pytest.mark.parametrize("culled_only", [False, True])
@pytest.mark.parametrize("name", shipped_rooms())
def test_shipped_rooms_ping_for_ping(name, culled_only):
    # and they hear something; per kind where the culled code runs
    assert compare(load_room(name), pings=40, by_kind=culled_only, culled_only=culled_only) > 40


@pytest.mark.parametrize("walls", [40, 400])
def test_generated_halls_ping_for_ping(walls):
    room = load_text(hall_toml(walls))
    assert len(room.segments()) == walls
    assert compare(room, pings=30 if walls == 40 else 2, by_kind=walls == 40) > (30 if walls == 40 else 2)


def test_dense_box_ping_for_ping():
    room = load_text(dense_toml(40))
    assert compare(room, pings=30, culled_only=True) > 30


def test_the_fast_model_keeps_no_face_pair_table():
    """Memory linear in faces: no dense faces x faces array at construction."""
    cfg = make_config(None)
    room = load_text(hall_toml(400))
    assert SonarAcoustics(room, cfg, 1)._facing is None
    assert SonarAcoustics(load_room("thesis-fig81"), cfg, 1)._facing[0].shape == (6, 6)  # few: dense
    pos, neg = ReferenceAcoustics(room, cfg, 1)._facing
    assert pos.shape == (400, 400)


def corridor_toml(length_m: float = 96.0) -> str:
    """A 3 m wide corridor, boxes along both sides every 3 m and posts between: a room longer
    than a ping's reach, so each ping is computed over only the faces near the robot."""
    out = ['name = "corridor"', "[robot]", "start = [1.5, 1.5, 0.0]", "[[wall]]",
           f"points = [[0, 0], [{length_m}, 0], [{length_m}, 3], [0, 3]]", "closed = true",
           'material = "rough"']
    for i, x in enumerate(range(3, int(length_m) - 2, 3)):
        y = 0.4 if i % 2 else 2.6
        mat = ("smooth", "rough", "absorbent")[i % 3]
        out += ["[[obstacle]]", 'shape = "box"', f"centre = [{x}, {y}]", "size = [0.6, 0.4]",
                f"angle = {(i * 29) % 90}", f'material = "{mat}"']
        if i % 12 == 0:
            out += ["[[obstacle]]", 'shape = "circle"', f"centre = [{x + 1.5}, {3 - y}]", "radius = 0.1"]
    return "\n".join(out) + "\n"


def test_long_corridor_ping_for_ping_over_the_faces_within_reach():
    room = load_text(corridor_toml())
    fast = SonarAcoustics(room, make_config(None), 1)
    sensors = random_pings(room, 1)[0]
    with fast._local(sensors):
        local = len(fast.a)
    assert local < len(room.segments()) / 2                 # most of the corridor is out of reach
    assert compare(room, pings=6, by_kind=False) > 6


def test_transducers_pressed_against_corners_and_wall_ends():
    """A collision can put a transducer millimetres from a box corner or a wall end, where the
    beam bounds are at their most delicate: the culled code must still agree ping for ping."""
    from world.robot import sensor_mounts
    room = load_room("obstacles-tight")
    cfg = make_config(None)
    ref, fast = ReferenceAcoustics(room, cfg, 3), SonarAcoustics(room, cfg, 3)
    fast.dense_max = {}
    mounts = sensor_mounts()
    heard = 0
    for vx, vy in ref.verts:
        for k, phi in enumerate(np.radians(np.arange(0, 360, 45))):
            for gap, off in ((0.0005, 0.0), (0.003, 0.9), (0.02, 1.5), (0.0005, -1.2)):
                i = k % 9                                   # this transducer sits `gap` from the vertex
                mx, my, ma = mounts[i]
                th = phi + math.pi - ma + off               # facing it, or `off` rad away
                sx, sy = vx + gap * math.cos(phi), vy + gap * math.sin(phi)
                x = sx - (mx * math.cos(th) - my * math.sin(th))
                y = sy - (mx * math.sin(th) + my * math.cos(th))
                group = [g for g in ([0, 3, 6], [1, 4, 7], [2, 5, 8]) if i in g][0]
                sensors = [(j, x + mounts[j][0] * math.cos(th) - mounts[j][1] * math.sin(th),
                            y + mounts[j][0] * math.sin(th) + mounts[j][1] * math.cos(th),
                            th + mounts[j][2]) for j in group]
                want = ref.echoes(sensors)
                assert fast.echoes(sensors) == want, (vx, vy, phi, gap)
                heard += sum(map(len, want))
    assert heard > 100
