"""Follow_Left_Wall (thesis 4.4.1 edge following; App. 4, TASK_LEFT_WALL_PRIO 19).

Side distance = distance[6] (-90 deg), diagonal = distance[7] (-45 deg, moved to -60 deg in
6.3.1). Transcribed; `stop == 1` (map closed / destination reached) holds both motors at 0.
The rule arithmetic shared with Follow_Right_Wall (its mirror image) is `follow_outputs`.

Policy params["far_band"] (issue 13; default "listing"): the printed rules (and 4.4.1's list of
them) steer back towards the edge only while the side reads 12-16 in; from 17 to 20 in no rule
acts unless the diagonal reads < 18 (veer away), so the robot drives straight on whatever heading
it has. After a convex corner's blind 90 deg pivot (2-3 deg off) the follower resumes at 17-19 in
and that small angle carries it past 20 in on the new wall: Detect_Convex_Corner_Or_Door then
records a second, false convex corner 20-40 in after the real one (measured on the generated
rooms, README *Mapping other rooms*).
  "listing" as printed.
  "steer" extends the "too far, veer towards it" rule to 17-20 in while the diagonal reads at
      most 30 in: the wall still runs on ahead (the last printed rule's own test, diagonal > 30,
      is its sign that the wall ends). The printed "side > 16 and diagonal > 22: straight on"
      then keeps its place only for a diagonal beyond 30 (a convex corner coming); held 3 deg
      away from the wall at 18 in the -60 deg diagonal reads about 23 in, which the printed rule
      drove straight on.
Why not the default: neither 4.4.1 nor the listing states a rule beyond 16 in; the thesis's
robot mapped its rooms without it (6.3.3), so the band's weakness may be this emulation's
pivot or sonar, not the text's: the fix stays a policy.
"""
from __future__ import annotations

from controller.kernel import OSTimeDlyHMSM
from controller.ports import forward, reverse


def follow_outputs(side: int, diagonal: int, d7: int, sign: int,
                   far_band: bool = False) -> tuple[int, int]:
    """(left_o, right_o) for the side (-90/+90) and diagonal sonar readings.

    The two printed functions are mirror images: `sign` = +1 for a left edge (too close ->
    left_o += 1, veer right), -1 for a right edge. `d7` is distance[7]: both printed functions
    test distance[7] > 30 in their last rule (for the right wall that is the left diagonal, kept
    as printed). `far_band` adds the "steer" policy's rule (module docstring).
    """
    left_o, right_o = 3, 3
    if side < 12:
        left_o += sign; right_o -= sign
    if side > 11 and side < 17:
        left_o -= sign; right_o += sign
    if side > 11 and diagonal < 18:
        left_o += sign; right_o -= sign
    if side < 12 and diagonal > 17:
        left_o -= sign; right_o += sign
    if side > 16 and diagonal > 22:
        left_o, right_o = 3, 3
    if side > 11 and side < 17 and d7 > 30:
        left_o, right_o = 3, 3
    if far_band and side > 16 and side <= 20 and diagonal <= 30:
        left_o -= sign; right_o += sign
    return left_o, right_o


def far_band(bb) -> bool:
    """The "far_band" policy (module docstring) is "steer"."""
    return bb.params.get("far_band", "listing") == "steer"


class FarBandReport:
    """One {"kind": "policy"} event at the first 10 ms pass of each stretch where "steer" acts."""

    def __init__(self):
        self.acting = False

    def note(self, bb, side: int, diagonal: int, out: tuple[int, int], listing: tuple[int, int]) -> None:
        acts = out != listing
        if acts and not self.acting:
            bb.emit("policy", name="far_band", value="steer", side=side, diagonal=diagonal,
                    outputs=list(out))
        self.acting = acts

    def outputs(self, bb, side: int, diagonal: int, d7: int, sign: int) -> tuple[int, int]:
        out = follow_outputs(side, diagonal, d7, sign, far_band(bb))
        if far_band(bb):
            self.note(bb, side, diagonal, out, follow_outputs(side, diagonal, d7, sign))
        return out


def set_follow(bb, left_o: int, right_o: int) -> None:
    bb.follow_left_motor_speed = abs(left_o) & 0xFF
    bb.follow_right_motor_speed = abs(right_o) & 0xFF
    bb.follow_left_motor_direction = forward if left_o >= 0 else reverse
    bb.follow_right_motor_direction = forward if right_o >= 0 else reverse


def Follow_Left_Wall(data) -> None:
    bb = data
    OSTimeDlyHMSM(0, 0, 2, 0)
    band = FarBandReport()
    while True:
        if bb.locked_onto_left_wall:
            if bb.stop == 1:
                set_follow(bb, 0, 0)
            else:
                d = bb.distance
                set_follow(bb, *band.outputs(bb, d[6], d[7], d[7], +1))
            bb.left_wall_following_behaviour_active = 1
        else:
            bb.left_wall_following_behaviour_active = 0
        OSTimeDlyHMSM(0, 0, 0, 10)
