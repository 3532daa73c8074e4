"""The run directory (`OUT`): made fresh, private and empty before any process starts.

`prepare(out, overwrite, socket)` returns the absolute path of a directory that is
  * a real directory (not a symbolic link), owned by the caller, mode 0700 whatever the umask;
  * empty: files from an earlier run (a stale `wires.vcd`, a symlink planted inside) can neither be
    hashed into the new summary nor be followed when the processes write their files. As only the
    caller can write into a 0700 directory, it stays free of foreign links for the whole run, so the
    processes may create their files with a plain open();
  * short enough that `<OUT>/bus.sock` fits a Unix socket address (107 bytes, sun_path less its NUL),
    when the run serves the bus monitor (TRACE on).
Every refusal is a `RunDirError` with one line (the launcher prints it and exits 2); every check
is made before anything is removed or created.

`OVERWRITE=1` empties an existing run directory first (one holding `summary.json` or `.parts/`):
entries are unlinked, never followed (a symlink is removed, its target untouched; subdirectories go
through shutil.rmtree, which does not follow links). A directory that is not a run is never emptied,
nor one that a live run still uses; an `OUT` that is a symbolic link is replaced by a fresh directory
(the link removed, its target untouched); an `OUT` that is a file is always refused.

`live_pids(out)` lists the processes of a run still working in `out` (read from /proc), used here
and by `python -m wire.summary`.

Not modelled: a concurrent writer with the caller's own uid (it can do anything the run can).
"""
from __future__ import annotations

import os
import shutil
import stat
from pathlib import Path

SUN_PATH_MAX = 107             # bytes of a Unix socket path: sizeof(sun_path) 108 less the NUL
SOCKET_NAME = "bus.sock"
DIR_MODE = 0o700
PARENT_MODE = 0o755            # a missing parent (runs/) is made, never group- or world-writable
SWITCH = {"1": True, "on": True, "yes": True, "0": False, "off": False, "no": False}


class RunDirError(Exception):
    """OUT cannot be used as this run's directory (one line, exit 2)."""


def overwrite_switch(text: str | None) -> bool:
    """OVERWRITE's value: unset/empty is 0."""
    if text in (None, ""):
        return False
    if text not in SWITCH:
        raise RunDirError(f"OVERWRITE={text!r}: must be 1 or 0")
    return SWITCH[text]


def socket_problem(out: Path, name: str = SOCKET_NAME) -> str | None:
    """Why `<out>/<name>` cannot be bound as a Unix socket, or None."""
    sock = os.path.join(os.path.realpath(out.parent), out.name, name)     # OUT as it will be made
    size = len(os.fsencode(sock))
    if size > SUN_PATH_MAX:
        return (f"OUT={str(out)!r}: its {name} path would be {size} bytes, over the {SUN_PATH_MAX}-byte "
                f"limit of a Unix socket path (AF_UNIX); give a shorter OUT")
    return None


def live_pids(out: Path) -> list[int]:
    """Processes of a run still working in `out` (their command line names its config part)."""
    config = os.fsencode(os.path.join(os.path.realpath(out), ".parts", "config.json"))
    pids = []
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            with open(f"/proc/{entry.name}/cmdline", "rb") as fh:
                args = fh.read().split(b"\0")
        except OSError:              # ended meanwhile, or not ours to read
            continue
        if config in args:
            pids.append(int(entry.name))
    return sorted(pids)


def is_run(out: Path) -> bool:
    """A run directory: a summary, or the parts a launcher left."""
    return any(os.path.lexists(out / name) for name in ("summary.json", ".parts"))


def _listing(out: Path) -> str:
    names = sorted(os.listdir(out))
    shown = ", ".join(names[:4]) + (", ..." if len(names) > 4 else "")
    return f"{len(names)} entr{'y' if len(names) == 1 else 'ies'}: {shown}"


def _refusal(out: Path, overwrite: bool) -> str | None:
    """Why OUT as it stands cannot become the run directory; None when it can (after clearing)."""
    try:
        st = os.lstat(out)
    except FileNotFoundError:
        return None
    except OSError as exc:
        return f"OUT={str(out)!r}: {exc.strerror}"
    if stat.S_ISLNK(st.st_mode):
        if overwrite:
            return None
        return (f"OUT={str(out)!r}: is a symbolic link (to {os.readlink(out)!r}); give a real directory, "
                f"or OVERWRITE=1 to replace the link (not its target) by a fresh directory")
    if not stat.S_ISDIR(st.st_mode):
        return f"OUT={str(out)!r}: is a file, not a directory"
    if st.st_uid != os.geteuid():
        return f"OUT={str(out)!r}: belongs to uid {st.st_uid}, not to you (uid {os.geteuid()})"
    if not os.listdir(out):
        return None
    pids = live_pids(out)
    if pids:
        return f"OUT={str(out)!r}: a run is still working in it (pids {', '.join(map(str, pids))})"
    if not overwrite:
        hint = ""
        if os.path.lexists(out / ".parts") and not os.path.lexists(out / "summary.json"):
            hint = f" (an interrupted run: `python -m wire.summary {out}` writes its summary)"
        return (f"OUT={str(out)!r}: not empty ({_listing(out)}){hint}; give a new or empty directory, "
                f"or OVERWRITE=1 to remove what it holds first")
    if not is_run(out):
        return (f"OUT={str(out)!r}: OVERWRITE=1 empties only a run directory (one with summary.json or "
                f".parts/), and this one holds neither ({_listing(out)})")
    return None


def _clear(out: Path) -> None:
    """Remove OUT's entries without following any link (OUT itself if it is a link)."""
    if os.path.islink(out):
        os.unlink(out)
        return
    if not os.path.isdir(out):
        return
    for entry in os.scandir(out):
        if entry.is_dir(follow_symlinks=False):
            shutil.rmtree(entry.path)           # fd-based on Linux: never follows a link inside
        else:
            os.unlink(entry.path)


def _make(out: Path) -> None:
    """Missing parents at most 0755, OUT itself 0700 (chmod: the umask only takes bits away)."""
    missing = [p for p in [out, *out.parents] if not os.path.lexists(p)]
    for p in reversed(missing):
        try:
            os.mkdir(p, DIR_MODE if p == out else PARENT_MODE)
        except FileExistsError:
            if p == out or not os.path.isdir(p):    # a parent made meanwhile by a run beside us is fine
                raise
    fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    try:
        os.fchmod(fd, DIR_MODE)
    finally:
        os.close(fd)


def prepare(out: str | Path, overwrite: bool = False, socket: bool = True) -> Path:
    """A fresh, empty, 0700 run directory at `out` (see the module docstring), as an absolute path."""
    if "\0" in str(out):
        raise RunDirError(f"OUT={str(out)!r}: holds a NUL byte")
    out = Path(os.path.abspath(out))
    problem = (socket and socket_problem(out)) or _refusal(out, overwrite)
    if problem:
        raise RunDirError(problem)
    try:
        _clear(out)
        _make(out)
    except OSError as exc:
        raise RunDirError(f"OUT={str(out)!r}: {exc.strerror or exc}") from None
    st = os.lstat(out)
    if not stat.S_ISDIR(st.st_mode) or os.listdir(out):     # someone raced us: refuse, do not follow
        raise RunDirError(f"OUT={str(out)!r}: changed while being prepared; try again")
    return Path(os.path.realpath(out))
