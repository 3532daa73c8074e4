"""CONTROLLER=c: the C program built against the runtime (controller/c/), by the Makefile.

`build(source)` runs `make build/c/<name> C_PROGRAM=<source>` in the repository and returns the
executable; a PROGRAM that is already an executable is run as it is. A missing compiler, a
missing make or a program that does not compile is one ConfigError line (the compiler's own
messages go to stderr first), so `make sim CONTROLLER=c` exits 2 before any process starts.
"""
from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
import sys
from pathlib import Path

from wire.config import ConfigError

REPO = Path(__file__).resolve().parent.parent
BUILD = REPO / "build" / "c"
INSTALL = "apt-get install gcc make"


def exe_name(source: Path) -> str:
    return source.stem if source.suffix == ".c" else source.name


def build(source: str, compiler: str | None = None) -> str:
    """The executable of PROGRAM `source` (absolute), built if it is a .c file or a directory."""
    src = Path(source)
    if src.is_file() and src.suffix != ".c":
        return str(src)                       # an executable the user linked with the runtime
    cc = compiler or os.environ.get("CC") or "gcc"
    if shutil.which(cc) is None:
        raise ConfigError(f"CONTROLLER=c needs a C compiler ({cc} not found): {INSTALL}")
    if shutil.which("make") is None:
        raise ConfigError(f"CONTROLLER=c builds with make (not found): {INSTALL}")
    target = BUILD / exe_name(src)
    cmd = ["make", "--no-print-directory", "-s", "-C", str(REPO), f"CC={cc}",
           f"C_PROGRAM={src}", str(target.relative_to(REPO))]
    BUILD.mkdir(parents=True, exist_ok=True)
    with open(BUILD / ".lock", "w") as lock:        # two runs starting at once build in turn
        fcntl.flock(lock, fcntl.LOCK_EX)
        done = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if done.returncode != 0:
        sys.stderr.write(done.stdout)
        raise ConfigError(f"PROGRAM={source}: does not build with the runtime (compiler output above)")
    return str(target)
