"""`python -m world.snapshot`: the sonar beams and readings of a run at chosen moments.

The picture is read back as a user would: its PNG Title chunk (PIL) and its pixels; the packet
drawn is checked against sonar.csv read with the csv module.
"""
import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from wire.inproc import run_inprocess
from world.snapshot import main, snapshot

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    run_inprocess("wander", "obstacles", seed=1, until_s=6, out_dir=out)
    return out


def accepted(run):
    with open(run / "sonar.csv") as fh:
        return [(float(r["t"]), r) for r in csv.DictReader(fh)]


def red_dots(png):
    """Pixels of the readings' tab:red end points."""
    return int(np.all(np.asarray(Image.open(png).convert("RGB")) == (214, 39, 40), axis=-1).sum())


def title(png):
    return Image.open(png).text["Title"]


def test_snapshot_draws_the_beams_of_a_run_at_a_moment(run):
    assert json.loads((run / "summary.json").read_text())["room_source"] == "obstacles"
    png = snapshot(run, 5.0)
    assert png.name == "sonar-5.png" and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert red_dots(png) > 9 * 4               # nine readings drawn


def test_before_the_first_packet_no_readings_are_drawn_from_the_future(run):
    first = accepted(run)[0][0]
    assert first > 1.0                         # the first packet is accepted after 1 s (2.6 s)
    png = snapshot(run, 1.0)
    assert title(png).endswith("t = 1.00 s: no sonar packet accepted yet")
    assert red_dots(png) == 0                  # no reading's tab:red dot


def test_the_packet_drawn_is_the_last_accepted_at_or_before_t_and_its_age_is_shown(run):
    times = [t for t, _ in accepted(run)]
    t = round(times[2] - 0.01, 2)              # just before the third packet: the second is drawn
    assert title(snapshot(run, t)).endswith(
        f"t = {t:.2f} s: packet accepted at {times[1]:.6f} s ({t - times[1]:.6f} s old)")
    exact = times[2]                           # at the very time of acceptance: that packet, age 0
    assert title(snapshot(run, exact)).endswith(f"packet accepted at {exact:.6f} s (0.00 s old)")


def test_two_moments_a_microsecond_apart_are_two_pictures_each_saying_its_time(run):
    """sonar.csv's times have six decimals: T at the acceptance and 2 us before it are two
    files, one with that packet and one with the previous, and each title's numbers read back
    as T, the packet's time and the age (T:g and two decimals made them alike)."""
    times = [t for t, _ in accepted(run)]
    at, before = times[2], round(times[2] - 2e-6, 6)
    a, b = snapshot(run, before), snapshot(run, at)
    assert a != b and a.exists() and b.exists() and float(b.name[6:-4]) == at
    assert f"pose at {int(at * 10) / 10:.1f} s; t = " in title(b)   # the trajectory row drawn
    for png, t, packet in ((a, before, times[1]), (b, at, at)):
        got = re.search(r"t = (\S+) s: packet accepted at (\S+) s \((\S+) s old\)", title(png))
        assert [float(x) for x in got.groups()] == [t, packet, round(t - packet, 9)], title(png)


@pytest.mark.parametrize("t", ["-0.5", "6.5", "nan"])
def test_times_outside_the_run_are_refused_in_one_line(run, capsys, t):
    assert main([str(run), t]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "outside the run (0 .. 6 s)" in err
    assert not list(run.glob(f"sonar-{t}*.png"))


def test_snapshot_rejects_bad_times(tmp_path, capsys):
    assert main([str(tmp_path), "soon"]) == 2
    assert "virtual seconds" in capsys.readouterr().err


def test_a_missing_or_partial_run_directory_is_one_line_exit_2(tmp_path):
    for target, says in ((tmp_path / "nowhere", "no such run directory"), (tmp_path, "no summary.json")):
        p = subprocess.run([sys.executable, "-m", "world.snapshot", str(target), "1"], cwd=ROOT,
                           capture_output=True, text=True)
        assert (p.returncode, p.stdout) == (2, "")
        assert p.stderr.count("\n") == 1 and says in p.stderr and "Traceback" not in p.stderr


def test_help_exits_0_and_says_what_is_drawn():
    p = subprocess.run([sys.executable, "-m", "world.snapshot", "--help"], cwd=ROOT,
                       capture_output=True, text=True)
    assert p.returncode == 0 and "RUN_DIR" in p.stdout and "its age" in p.stdout
