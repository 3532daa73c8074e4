"""The conformance kit can be seen to fail: aimed (--bus) at a locomotion board with a stuck AD
line it reports the left chip's round trip, in hex; aimed at one device it runs only that one's tests.
"""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KIT = ROOT / "tests" / "conformance"


def kit(*args):
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-rfs", "-p", "no:cacheprovider", *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)


def serve_locomotion(tmp_path, faults):
    fault_file = tmp_path / "faults.toml"
    fault_file.write_text(faults)
    p = subprocess.Popen([sys.executable, "-m", "wire.serve", "locomotion", "--bus", str(tmp_path / "bus.sock"),
                          "--faults", str(fault_file), "--once", "--events", str(tmp_path / "events.jsonl")],
                         cwd=ROOT, stdout=subprocess.PIPE, text=True)
    ready = p.stdout.readline().split()
    assert ready[0] == "bus", ready
    return p, ready[1]


def test_a_stuck_ad_line_of_the_left_chip_fails_its_round_trip(tmp_path):
    """PC0 held at 1: 37H (the old only value) has D0 set and passed; AAH and 00H now fail."""
    p, sock = serve_locomotion(tmp_path, '[[fault]]\nid = "pc0"\nwire = "ppi1-portc"\nkind = "stuck-bit"\n'
                                         'bit = 0\nvalue = 1\n')
    try:
        r = kit(str(KIT / "test_locomotion_bus.py"), f"--bus={sock}", "-k", "read_back or reads_back")
    finally:
        p.terminate()
        p.wait(timeout=10)
    out = r.stdout
    assert r.returncode == 1, out
    failed = [line.split("::")[1].split(" - ")[0] for line in out.splitlines() if line.startswith("FAILED")]
    assert failed == ["test_an_hctl_register_reads_back_what_the_listing_wrote[left]"], out
    assert "1 failed, 2 passed" in out, out       # the right chip (port B); the 8255 latch test reads
    for wrote, got in (("AA", "AB"), ("00", "01")):  # the latch, not the shorted net (8255A mode 0)
        assert (f"left HCTL-1100 R20H (filter zero A) after writing {wrote}H: expected 0x{wrote}, "
                f"got 0x{got} (D0 reads 1); datasheet: R20H is read/write at any time") in out, out
    assert "writing 55H" not in out and "writing FFH" not in out, out   # D0 already 1: these pass


def test_only_the_device_aimed_at_is_checked():
    r = kit(str(KIT), "--sonar-port=/nonexistent/pty", "-k", "not stream")
    assert r.returncode == 0, r.stdout             # no locomotion board started, none failed
    assert "9 skipped" in r.stdout and "not aimed at: only --sonar-port given" in r.stdout
    r = kit(str(KIT / "test_sonar_stream.py"), "--bus=/nonexistent/bus.sock")
    assert r.returncode == 0 and "4 skipped" in r.stdout and "not aimed at: only --bus given" in r.stdout, r.stdout


def test_a_stuck_ad_line_of_the_right_chip_fails_its_round_trip_and_its_preset(tmp_path):
    """PB7 held at 0 (the right chip's D7): the round trip with AAH/FFH and the preset, which
    loads 965A3CH and its complement (01H 02H 03H never set D7), both fail, each bit named."""
    p, sock = serve_locomotion(tmp_path, '[[fault]]\nid = "pb7"\nwire = "ppi1-portb"\nkind = "stuck-bit"\n'
                                         'bit = 7\nvalue = 0\n')
    try:
        r = kit(str(KIT / "test_locomotion_bus.py"), f"--bus={sock}", "-k", "right and (reads_back or preset)")
    finally:
        p.terminate()
        p.wait(timeout=10)
    out = r.stdout
    assert r.returncode == 1 and "2 failed" in out, out
    assert ("right HCTL-1100 actual position R12H-R14H (R14H read first) after preset 96H, 5AH, 3CH in "
            "R15H-R17H: expected 0x965A3C, got 0x165A3C (D23 reads 0)") in out, out
    assert "after preset 69H, A5H, C3H in R15H-R17H: expected 0x69A5C3, got 0x692543 (D7 reads 0, D15 reads 0)" in out
