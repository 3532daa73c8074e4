"""`python -m wire.busdiff A.asc B.asc`: where two bus traces part.

Two runs of different controllers (CONTROLLER=python and c, README "Bring your own
controller") or of one controller before and after a change are aligned cycle by cycle on
(direction, address, value), times aside; the first cycle where they differ is printed with the
cycles before it (both times) and after it on each side, the ports named as in the listing
(ppi_porta, ...). The first cycle whose time differs while the cycle itself is the same is
reported too: the same program at another speed. `--until S` compares the first S virtual
seconds only. Exit status: 0 the same, 1 they differ, 2 a file that is not a bus.asc.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

PORT_NAMES = {0x300: "ppi_porta", 0x301: "ppi_portb", 0x302: "ppi_portc", 0x303: "ppi_control",
              0x308: "ppi_porta2", 0x309: "ppi_portb2", 0x30A: "ppi_portc2", 0x30B: "ppi_control2",
              0x310: "adc_in1", 0x311: "adc_in2"}


class NotATrace(Exception):
    pass


def read_asc(path: str, until_s: float | None = None) -> list[tuple[float, str, int, int]]:
    """The cycles of a bus.asc: (t_s, "Rx"|"Tx", address, value), in file order."""
    cycles = []
    try:
        fh = open(path, encoding="ascii", errors="replace")
    except OSError as exc:
        raise NotATrace(f"{path}: {exc.strerror}") from None
    with fh:
        header = fh.readline()
        if not header.startswith("date "):
            raise NotATrace(f"{path}: not an ASC trace (its first line is {header[:40]!r})")
        for n, line in enumerate(fh, 2):
            f = line.split()
            if len(f) != 7 or f[3] not in ("Rx", "Tx") or f[4] != "d":
                continue                       # header, Start of measurement, comments
            try:
                t, address, value = float(f[0]), int(f[2], 16), int(f[6], 16)
            except ValueError:
                raise NotATrace(f"{path}:{n}: not a cycle: {line.strip()[:60]!r}") from None
            if until_s is not None and t >= until_s:
                break
            cycles.append((t, f[3], address, value))
    return cycles


def key(c) -> tuple[str, int, int]:
    return c[1], c[2], c[3]


def first_divergence(a: list, b: list) -> int | None:
    """Index of the first cycle that differs (or where one trace ends); None if the same."""
    for i, (x, y) in enumerate(zip(a, b)):
        if key(x) != key(y):
            return i
    return None if len(a) == len(b) else min(len(a), len(b))


def first_time_difference(a: list, b: list, upto: int) -> int | None:
    for i in range(upto):
        if a[i][0] != b[i][0]:
            return i
    return None


def show(c) -> str:
    t, rx, address, value = c
    name = PORT_NAMES.get(address, "")
    return f"{t:12.6f}  {'read ' if rx == 'Rx' else 'write'} 0x{address:03X} {name:<12} {value:02X}"


def report(a: list, b: list, names: tuple[str, str], context: int, out=None) -> int:
    out = out or sys.stdout
    na, nb = names
    print(f"A: {na} ({len(a)} cycles)\nB: {nb} ({len(b)} cycles)", file=out)
    i = first_divergence(a, b)
    same = len(a) if i is None else i
    td = first_time_difference(a, b, same)
    if td is not None:
        print(f"first time difference at cycle {td}: A {a[td][0]:.6f} s, B {b[td][0]:.6f} s, the "
              f"same cycle ({show(a[td])[14:].strip()})", file=out)
    if i is None:
        print(f"the same {len(a)} cycles (direction, address, value)", file=out)
        return 0
    last = f" (A to {a[i - 1][0]:.6f} s, B to {b[i - 1][0]:.6f} s)" if i else ""
    print(f"the same for the first {i} cycles{last}; first divergence at cycle {i}:", file=out)
    width = 48
    head = f"{'t (s)':>12}  {'dir':<5} {'addr':<5} {'port':<12} val"
    print(f"  {'':>8}  {'A':<{width}}  B\n  {'cycle':>8}  {head:<{width}}  {head}", file=out)
    for j in range(max(0, i - context), i):
        print(f"  {j:>8}  {show(a[j]):<{width}}  {show(b[j])}", file=out)
    for j in range(i, i + context + 1):
        left = show(a[j]) if j < len(a) else "(A ends)" if j == len(a) else ""
        right = show(b[j]) if j < len(b) else "(B ends)" if j == len(b) else ""
        mark = ">" if j == i else " "
        print(f"{mark} {j:>8}  {left:<{width}}  {right}", file=out)
    return 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m wire.busdiff", description=__doc__.split("\n\n")[0])
    ap.add_argument("a", help="bus.asc of run A")
    ap.add_argument("b", help="bus.asc of run B")
    ap.add_argument("--context", type=int, default=6, help="cycles shown around the divergence (6)")
    ap.add_argument("--until", type=float, default=None, help="compare the first S virtual seconds")
    args = ap.parse_args(argv)
    if args.context < 0 or (args.until is not None and not args.until > 0):
        print("busdiff: --context must be >= 0 and --until > 0", file=sys.stderr)
        return 2
    try:
        a, b = read_asc(args.a, args.until), read_asc(args.b, args.until)
    except NotATrace as exc:
        print(f"busdiff: {exc}", file=sys.stderr)
        return 2
    return report(a, b, (str(Path(args.a)), str(Path(args.b))), args.context)


if __name__ == "__main__":
    sys.exit(main())
