"""Run directory hygiene (wire.rundir): OUT fresh, empty, 0700, never followed through a symlink,
refused with one line and exit 2 before any process starts when it cannot be used."""
import json
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wire.rundir import SUN_PATH_MAX, RunDirError, live_pids, prepare

ROOT = Path(__file__).resolve().parents[1]


def sim(*args, umask=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "wire.sim", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout,
                          preexec_fn=(lambda: os.umask(umask)) if umask is not None else None)


def refused(r) -> str:
    """The run was refused before it started: exit 2 and one line on stderr, no traceback."""
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "run directory" not in r.stdout          # no process was started
    return lines[0]


def mode(path: Path) -> int:
    return stat.S_IMODE(os.lstat(path).st_mode)


def long_out(base: Path, sock_bytes: int) -> Path:
    """A directory under `base` whose bus.sock path is exactly `sock_bytes` long."""
    fill = sock_bytes - len(os.fsencode(os.path.realpath(base))) - len("/bus.sock") - 1
    return base / ("d" * fill)


# ------------------------------------------------------------------------------ prepare() alone
def test_umask_000_gives_a_0700_run_directory_and_parents_never_group_writable(tmp_path):
    old = os.umask(0)
    try:
        out = prepare(tmp_path / "runs" / "r1")
    finally:
        os.umask(old)
    assert mode(out) == 0o700
    assert mode(tmp_path / "runs") == 0o755


def test_an_existing_empty_directory_is_used_and_made_0700(tmp_path):
    (tmp_path / "r").mkdir(mode=0o777)
    os.chmod(tmp_path / "r", 0o777)
    assert prepare(tmp_path / "r") == (tmp_path / "r").resolve()
    assert mode(tmp_path / "r") == 0o700


def test_overwrite_removes_symlinks_inside_out_not_what_they_point_to(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "precious.txt").write_text("keep me\n")
    out = tmp_path / "run"
    (out / ".parts").mkdir(parents=True)
    (out / "summary.json").write_text("{}")
    (out / "wires.vcd").write_text("stale\n")
    (out / "serial.log").symlink_to(outside / "precious.txt")
    (out / ".parts" / "into").symlink_to(outside)           # a link to a directory, one level down
    (out / "linkdir").symlink_to(outside, target_is_directory=True)
    assert prepare(out, overwrite=True) == out.resolve()
    assert os.listdir(out) == []
    assert (outside / "precious.txt").read_text() == "keep me\n"
    assert os.listdir(outside) == ["precious.txt"]


def test_overwrite_empties_only_a_run_directory(tmp_path):
    (tmp_path / "notes.txt").write_text("mine\n")
    with pytest.raises(RunDirError, match="only a run directory"):
        prepare(tmp_path, overwrite=True)
    assert (tmp_path / "notes.txt").read_text() == "mine\n"


def test_out_that_is_a_symlink_is_refused_then_replaced_by_overwrite_target_untouched(tmp_path):
    target = tmp_path / "elsewhere"
    target.mkdir()
    (target / "summary.json").write_text("{}")
    link = tmp_path / "run"
    link.symlink_to(target)
    with pytest.raises(RunDirError, match="symbolic link"):
        prepare(link)
    out = prepare(link, overwrite=True)
    assert out == link and not link.is_symlink() and link.is_dir()
    assert (target / "summary.json").read_text() == "{}"


def test_socket_path_limit_is_107_bytes_and_only_when_the_socket_is_served(tmp_path):
    ok, too_long = long_out(tmp_path, SUN_PATH_MAX), long_out(tmp_path, SUN_PATH_MAX + 1)
    prepare(ok)                                               # 107 bytes: binds (checked below)
    import socket
    s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    s.bind(str(ok / "bus.sock"))
    s.close()
    with pytest.raises(RunDirError, match="107-byte limit"):
        prepare(too_long)
    assert not too_long.exists()
    prepare(too_long, socket=False)                           # TRACE=0 serves no socket


# ------------------------------------------------------------------------------ through `python -m wire.sim`
def test_non_empty_out_refused_before_anything_starts_and_left_as_it_was(tmp_path):
    (tmp_path / "wires.vcd").write_text("an earlier run's\n")
    line = refused(sim("MISSION=cruise", "ROOM=empty", "UNTIL=1", f"OUT={tmp_path}"))
    assert "not empty" in line and "OVERWRITE=1" in line
    assert os.listdir(tmp_path) == ["wires.vcd"]


def test_out_whose_bus_sock_exceeds_the_unix_limit_refused_with_the_limit(tmp_path):
    out = long_out(tmp_path, SUN_PATH_MAX + 1)
    line = refused(sim("MISSION=cruise", "ROOM=empty", "UNTIL=1", f"OUT={out}"))
    assert "107-byte limit" in line and "bus.sock" in line
    assert not out.exists()


@pytest.mark.parametrize("kind", ["file", "symlink"])
def test_out_that_is_a_file_or_a_symlink_refused(tmp_path, kind):
    out = tmp_path / "out"
    if kind == "file":
        out.write_text("not a directory\n")
    else:
        (tmp_path / "real").mkdir()
        out.symlink_to(tmp_path / "real")
    line = refused(sim("MISSION=cruise", "ROOM=empty", "UNTIL=1", f"OUT={out}"))
    assert ("is a file" if kind == "file" else "symbolic link") in line
    if kind == "file":
        assert out.read_text() == "not a directory\n"
    else:
        assert out.is_symlink() and os.listdir(tmp_path / "real") == []


def test_overwrite_value_checked(tmp_path):
    line = refused(sim("MISSION=cruise", "ROOM=empty", "UNTIL=1", f"OUT={tmp_path}", "OVERWRITE=2"))
    assert line == "sim: OVERWRITE='2': must be 1 or 0"


@pytest.fixture(scope="module")
def overwritten_run(tmp_path_factory):
    """A finished run directory with a planted symlink and a stale wires.vcd, run again over with
    OVERWRITE=1 under umask 000."""
    base = tmp_path_factory.mktemp("hygiene")
    outside = base / "outside.txt"
    outside.write_text("outside the run\n")
    out = base / "run"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    (out / "wires.vcd").write_text("$comment a stale trace $end\n")
    for name in ("trajectory.csv", "serial.log", "bus.asc", "events.jsonl", "bus.sock"):
        (out / name).symlink_to(outside)
    r = sim("MISSION=cruise", "ROOM=empty", "UNTIL=2", f"OUT={out}", "OVERWRITE=1", umask=0)
    return r, out, outside


def test_overwrite_run_writes_through_no_symlink_and_hashes_no_stale_vcd(overwritten_run):
    r, out, outside = overwritten_run
    assert r.returncode == 0, r.stderr
    assert outside.read_text() == "outside the run\n"
    assert not any(p.is_symlink() for p in out.iterdir())
    assert not (out / "wires.vcd").exists()
    s = json.loads((out / "summary.json").read_text())
    assert s["digests"]["wires"] is None and s["digests"]["serial"] is not None
    assert s["virtual_seconds"] == 2.0


def test_run_directory_is_0700_under_umask_000(overwritten_run):
    r, out, _ = overwritten_run
    assert r.returncode == 0, r.stderr
    assert mode(out) == 0o700
    # and what the run writes into it is its owner's alone too (attach.json was 0666)
    assert {p.name: oct(mode(p)) for p in out.rglob("*") if mode(p) & 0o077} == {}


def test_overwrite_refused_while_a_run_still_works_in_out(tmp_path):
    out = tmp_path / "run"
    (out / ".parts").mkdir(parents=True)
    (out / ".parts" / "config.json").write_text("{}")
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", "--config",
                               str((out / ".parts" / "config.json").resolve())])
    try:
        deadline = time.monotonic() + 10
        while not live_pids(out) and time.monotonic() < deadline:
            time.sleep(0.05)
        with pytest.raises(RunDirError, match=f"still working in it \\(pids {holder.pid}\\)"):
            prepare(out, overwrite=True)
        assert (out / ".parts" / "config.json").exists()
    finally:
        holder.kill()
        holder.wait()


def test_a_parent_made_meanwhile_by_a_run_beside_it_is_no_error(tmp_path, monkeypatch):
    """Two launchers making OUT=<new parent>/a and <new parent>/b at the same moment (a campaign
    starts runs side by side): the one whose mkdir of the parent finds it made by the other goes
    on. The race is replayed: the parent exists, but was missing when the run looked."""
    import wire.rundir as rundir
    parent = tmp_path / "new"
    parent.mkdir()
    real = os.path.lexists
    monkeypatch.setattr(rundir.os.path, "lexists", lambda p: False if Path(p) == parent else real(p))
    out = prepare(parent / "run", socket=False)
    assert out.is_dir() and stat.S_IMODE(os.stat(out).st_mode) == 0o700
