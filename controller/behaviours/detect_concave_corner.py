"""Detect_Concave_Corner (thesis 4.4.2, Figs. 43-44; App. 4, TASK_CONCAVE_PRIO 20).

Front sonar distance[8] < 14 in while following an edge = concave corner: turn on the spot at
speed 2 until the side/diagonal difference reaches 1 and both front sonars read more than 18 in,
stop for 1 s, flag concave_corner_complete (Mapping then stores distance_behind) and restart the
counters. Transcribed. The corner is reported to the host as a {"kind": "landmark"} event.

Policy params["concave_front"] (issue 13; default "listing"): the listing watches distance[8]
(the forward sensor left of the centre line, 360 deg) for either edge. Following a right edge
that is the forward sensor away from the wall: a corner standing in from the wall side (a box's
face met end on) is seen at 6-10 in by distance[0] while distance[8] looks past it, and the robot
drives into it (a `stuck` event in follow_right_wall, measured on the generated rooms).
  "listing" as printed: distance[8] < 14 for both edges.
  "mirrored": distance[0] < 14 (the 0 deg sensor, right of the centre line) for a right edge,
      the mirror of the left edge's distance[8], as Follow_Right_Wall mirrors 6 -> 2, 7 -> 1.
      The turn's end (both forward sensors over 18 in) is unchanged. A {"kind": "policy"}
      event (both readings) marks each turn the printed test would not have begun then.
Why not the default: 4.4.2 says "monitoring one of the forward looking sonar sensors" and, for a
right hand edge, "The only difference is the sonar sensors employed", which does not say
whether the forward one changes; the printed code does not change it.

Policy params["concave_exit"] (issue 13; default "listing"): "parallel" runs, after the turn and
the counter reset, the manoeuvre of convex_pivot="parallel" (controller/behaviours/
convex_parallel.py: measure the heading error from the side sonar against the odometer, turn
parallel, come to 13 in), with this behaviour's motor outputs. Evidence and why not the
default: there (4.4.2 ends the turn on the sonar test alone).
"""
from __future__ import annotations

from controller.behaviours import convex_parallel
from controller.kernel import OSTimeDlyHMSM
from controller.motion import Clear_Motor_Flag_Registers, Reset_Motor_Counters
from controller.ports import forward, reverse


def _turn(bb, left_dir: int, right_dir: int, diagonal: int, side: int) -> None:
    bb.concave_corner = 1
    bb.concave_turns += 1                  # for Detect_Convex_Corner_Or_Door's drive_on_concave
    bb.concave_left_motor_speed = 2
    bb.concave_left_motor_direction = left_dir
    bb.concave_right_motor_speed = 2
    bb.concave_right_motor_direction = right_dir
    bb.concave_corner_behaviour_active = 1
    bb.emit("landmark", type="concave", stage="detected")

    d = bb.distance
    diff = d[diagonal] - d[side]
    while diff < 1 or d[8] < 18 or d[0] < 18:
        diff = d[diagonal] - d[side]
        OSTimeDlyHMSM(0, 0, 0, 10)

    bb.concave_left_motor_speed = 0
    bb.concave_left_motor_direction = forward
    bb.concave_right_motor_speed = 0
    bb.concave_right_motor_direction = forward
    OSTimeDlyHMSM(0, 0, 1, 0)
    bb.concave_corner_complete = 1

    Clear_Motor_Flag_Registers()
    Reset_Motor_Counters()
    if bb.params.get("concave_exit", "listing") == "parallel":
        convex_parallel.align(bb, side, left_edge=(side == 6), group="concave", name="concave_exit")


def _right_front(bb) -> int:
    """The forward sensor watched for a right edge (module docstring, concave_front)."""
    return 0 if bb.params.get("concave_front", "listing") == "mirrored" else 8


def Detect_Concave_Corner(data) -> None:
    bb = data
    OSTimeDlyHMSM(0, 0, 2, 0)
    while True:
        d = bb.distance
        if d[8] < 14 and bb.left_wall_following_behaviour_active:
            _turn(bb, forward, reverse, diagonal=7, side=6)
        elif d[_right_front(bb)] < 14 and bb.right_wall_following_behaviour_active:
            if d[8] >= 14:                 # "mirrored" turns where the printed test would not
                bb.emit("policy", name="concave_front", value="mirrored", d0=d[0], d8=d[8])
            _turn(bb, reverse, forward, diagonal=1, side=2)
        else:
            bb.concave_corner_behaviour_active = 0
        OSTimeDlyHMSM(0, 0, 0, 10)
