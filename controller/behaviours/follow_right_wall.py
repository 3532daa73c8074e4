"""Follow_Right_Wall (thesis 4.4.1; App. 4, TASK_RIGHT_WALL_PRIO 22).

Side distance = distance[2] (+90 deg), diagonal = distance[1] (+45 deg): the mirror image of
Follow_Left_Wall, whose rule arithmetic it shares (`follow_outputs`).

Policy params["right_wall_last_rule"] (issue 13): the printed function's last rule,
`if (distance[2] > 11 && distance[2] < 17 && distance[7] > 30) { left_o = 3; right_o = 3; }`,
tests distance[7], the LEFT diagonal, where every other rule of the function is the mirror of
Follow_Left_Wall with 6 -> 2 and 7 -> 1.
  "mirrored" (default) tests distance[1], the right diagonal, as the mirror of Follow_Left_Wall's
      last rule (there: in the 12-16 in band, a diagonal beyond 30 in means the wall ends ahead,
      so drive straight on towards the convex corner).
  "listing" tests distance[7] as printed. On the wall-side of a room the left diagonal looks
      into the open room and reads beyond 30 in nearly always, so in the 12-16 in band the rule
      that steers back towards the wall (distance[2] > 11 && < 17: left_o += 1) is undone every
      10 ms: the robot keeps whatever small angle it has away from the wall, drifts out until
      distance[2] > 20 and distance[1] > 25, and Detect_Convex_Corner_Or_Door takes the middle of
      the wall for a convex corner. Measured (issue 13, `python -m world.roomgen_eval`): the
      false convex drives the robot 9.5 s on into the next corner, where the corner and door
      manoeuvres end in the door branch's back-up loop against the wall (a `stuck` event).
Why "mirrored" is the default: 4.4.1 describes one edge-following rule set for either side
("The edge following behaviour was tested for both left and right sided edges. In all cases, the
results were the same", 6.3.1); the printed rule cannot give that, so it is taken as a copy slip
(the function is Follow_Left_Wall's text with 6 -> 2 and 7 -> 1 applied everywhere but here).
When the two readings would give different outputs, a {"kind": "policy"} event says so at the
first 10 ms pass of each such stretch (which rule acted, and the two diagonals).
The "far_band" policy (follow_left_wall.py) acts here mirrored.
"""
from __future__ import annotations

from controller.behaviours.follow_left_wall import FarBandReport, far_band, follow_outputs, set_follow
from controller.kernel import OSTimeDlyHMSM

POLICY = "right_wall_last_rule"


def right_outputs(bb, d, band: FarBandReport | None = None) -> tuple[tuple[int, int], bool]:
    """(left_o, right_o) under the policy, and whether the printed rule would differ."""
    on = far_band(bb)
    listing = bb.params.get(POLICY, "mirrored") == "listing"
    d_last = d[7] if listing else d[1]
    mirrored = follow_outputs(d[2], d[1], d[1], -1, on)
    printed = follow_outputs(d[2], d[1], d[7], -1, on)
    if on and band is not None:
        band.note(bb, d[2], d[1], printed if listing else mirrored,
                  follow_outputs(d[2], d[1], d_last, -1))
    return (printed if listing else mirrored), mirrored != printed


def Follow_Right_Wall(data) -> None:
    bb = data
    OSTimeDlyHMSM(0, 0, 2, 0)
    differing = False
    band = FarBandReport()
    while True:
        if bb.locked_onto_right_wall:
            if bb.stop == 1:
                set_follow(bb, 0, 0)
            else:
                d = bb.distance
                outputs, differs = right_outputs(bb, d, band)
                if differs and not differing:
                    bb.emit("policy", name=POLICY, value=bb.params.get(POLICY, "mirrored"),
                            side=d[2], d1=d[1], d7=d[7], outputs=list(outputs))
                differing = differs
                set_follow(bb, *outputs)
            bb.right_wall_following_behaviour_active = 1
        else:
            bb.right_wall_following_behaviour_active = 0
        OSTimeDlyHMSM(0, 0, 0, 10)
