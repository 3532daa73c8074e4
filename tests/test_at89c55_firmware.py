"""The sonar firmware image: the committed Intel HEX is what `make firmware` makes of the
committed C source with the installed SDCC, and it is the listing the thesis prints (repaired)."""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from emulators.chips.mcs51 import FLASH_BYTES, load_hex

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "emulators" / "firmware" / "sonar.c"
IMAGE = ROOT / "emulators" / "firmware" / "sonar.ihx"


def need_sdcc() -> None:
    """On a developer's machine without SDCC the test skips; in CI (.ci/run installs it) it fails."""
    if shutil.which("sdcc") is None:
        why = "sdcc is not installed (apt-get install -y sdcc)"
        if os.environ.get("CI"):
            pytest.fail(why + ": .ci/run should have installed it")
        pytest.skip(why)


def test_the_committed_image_is_what_the_source_compiles_to(tmp_path):
    need_sdcc()
    shutil.copy(SOURCE, tmp_path / "sonar.c")
    done = subprocess.run(["make", "--no-print-directory", "-B", "firmware", f"FIRMWARE={tmp_path}/sonar"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert load_hex(tmp_path / "sonar.ihx") == load_hex(IMAGE), \
        "emulators/firmware/sonar.ihx is stale: run `make firmware` and commit it"


def test_the_image_fits_the_flash_and_starts_at_the_reset_vector():
    image = load_hex(IMAGE)
    assert max(image) < FLASH_BYTES and image[0] == 0x02          # LJMP from the reset vector
    assert 4000 < len(image) < 4600                               # robot.md §6: 4266 bytes of code


def test_the_source_marks_each_repair():
    code = SOURCE.read_text().split("*/", 1)[1]                  # after the header comment
    for n in (1, 2, 3):
        assert f"REPAIR {n}" in code, f"REPAIR {n} not marked where it is made"
    fmt = code.split('printf("', 1)[1].split('"', 1)[0]
    assert fmt == "S" + "%03d" * 9 + "E"
