"""Intel HEX images for the AT89C55's flash (Intel's "Hexadecimal Object File Format").

Records `:LLAAAATT<data>CC`: LL data bytes at address AAAA, type TT, checksum CC (the two's
complement of the sum of all other bytes). Types read: 00 data, 01 end of file, 02 extended
segment address, 04 extended linear address (03/05, start addresses, are accepted and ignored:
the 8051 starts at 0). Every mistake is a `HexError` with one line naming the file and line:
a bad character or length, a bad checksum, an unknown record type, data beyond the 20 KB flash,
two records writing one address with different bytes, a missing end-of-file record.
"""
from __future__ import annotations

from pathlib import Path

FLASH_BYTES = 20 * 1024


class HexError(ValueError):
    """A malformed or oversized image: one line, for the user."""


def parse_hex(text: str, name: str = "image", flash_bytes: int = FLASH_BYTES) -> dict[int, int]:
    """{address: byte} of an Intel HEX text."""
    image: dict[int, int] = {}
    base = 0
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line:
            continue
        where = f"{name}:{number}"
        if not line.startswith(":"):
            raise HexError(f"{where}: not an Intel HEX record (it must start with ':')")
        try:
            raw = bytes.fromhex(line[1:])
        except ValueError:
            raise HexError(f"{where}: bad hex digits in the record") from None
        if len(raw) < 5 or len(raw) != raw[0] + 5:
            raise HexError(f"{where}: record length does not match its byte count")
        if sum(raw) & 0xFF:
            want = (-sum(raw[:-1])) & 0xFF
            raise HexError(f"{where}: bad checksum 0x{raw[-1]:02X} (the record sums to 0x{want:02X})")
        count, addr, kind, data = raw[0], (raw[1] << 8) | raw[2], raw[3], raw[4:-1]
        if kind == 0x00:
            for i, b in enumerate(data):
                a = base + addr + i
                if a >= flash_bytes:
                    raise HexError(f"{where}: data at 0x{a:04X} is beyond the AT89C55's "
                                   f"{flash_bytes // 1024} KB flash (0x0000-0x{flash_bytes - 1:04X})")
                if image.get(a, b) != b:
                    raise HexError(f"{where}: address 0x{a:04X} written twice with different bytes")
                image[a] = b
        elif kind == 0x01:
            return image
        elif kind in (0x02, 0x04):
            if count != 2:
                raise HexError(f"{where}: address record type {kind:02X} must carry 2 bytes")
            value = (data[0] << 8) | data[1]
            base = value << 4 if kind == 0x02 else value << 16
        elif kind in (0x03, 0x05):
            continue
        else:
            raise HexError(f"{where}: unknown record type {kind:02X} (00-05 are defined)")
    raise HexError(f"{name}: no end-of-file record (type 01): the file is cut short")


def load_hex(path, flash_bytes: int = FLASH_BYTES) -> dict[int, int]:
    """{address: byte} of the Intel HEX file at `path`, or HexError with one line."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("ascii")
    except FileNotFoundError:
        raise HexError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise HexError(f"{path}: is a directory, not an Intel HEX file") from None
    except UnicodeDecodeError:
        raise HexError(f"{path}: not a text file (an Intel HEX image is ASCII)") from None
    except OSError as exc:
        raise HexError(f"{path}: cannot be read ({exc.strerror})") from None
    except ValueError:                               # a path holding a NUL byte
        raise HexError(f"{path!r}: not a usable file name") from None
    image = parse_hex(text, p.name, flash_bytes)
    if not image:
        raise HexError(f"{path}: holds no data records")
    return image
