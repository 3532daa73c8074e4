"""Intel HEX images for the AT89C55: records, checksums, the 20 KB flash, one-line errors."""
from __future__ import annotations

import pytest

from emulators.chips.mcs51 import HexError, load_hex, parse_hex


def record(addr: int, data: bytes, kind: int = 0) -> str:
    raw = bytes([len(data), addr >> 8, addr & 0xFF, kind]) + data
    return ":" + (raw + bytes([(-sum(raw)) & 0xFF])).hex().upper()


EOF_RECORD = ":00000001FF"


def test_data_records_land_at_their_addresses():
    text = "\n".join([record(0x0000, b"\x02\x00\x40"), record(0x0040, b"\x80\xFE"), EOF_RECORD])
    assert parse_hex(text) == {0: 0x02, 1: 0x00, 2: 0x40, 0x40: 0x80, 0x41: 0xFE}


def test_extended_linear_address_counts():
    text = "\n".join([record(0, b"\x00\x00", kind=4), record(0x10, b"\xAA"), EOF_RECORD])
    assert parse_hex(text) == {0x10: 0xAA}


@pytest.mark.parametrize("text,message", [
    (":0300000002004079\n" + EOF_RECORD, "bad checksum 0x79"),
    (":03000000020040\n" + EOF_RECORD, "record length"),
    ("0300000002004079\n", "must start with ':'"),
    (":03000000020G4079\n", "bad hex digits"),
    (":0000000AF6\n", "unknown record type 0A"),
    (record(0x5000, b"\x00") + "\n" + EOF_RECORD, "beyond the AT89C55's 20 KB flash"),
    (record(0x0000, b"\x00"), "no end-of-file record"),
    (record(0, b"\x01") + "\n" + record(0, b"\x02") + "\n" + EOF_RECORD, "written twice"),
])
def test_malformed_images_give_one_line(text, message):
    with pytest.raises(HexError) as exc:
        parse_hex(text, "fw.ihx")
    assert message in str(exc.value) and "\n" not in str(exc.value)
    assert str(exc.value).startswith("fw.ihx")


def test_a_file_that_is_not_there_or_not_text(tmp_path):
    with pytest.raises(HexError, match="no such file"):
        load_hex(tmp_path / "missing.ihx")
    binary = tmp_path / "fw.bin"
    binary.write_bytes(b"\x02\x00\xff\xfe")
    with pytest.raises(HexError, match="not a text file"):
        load_hex(binary)
    empty = tmp_path / "empty.ihx"
    empty.write_text(EOF_RECORD + "\n")
    with pytest.raises(HexError, match="no data records"):
        load_hex(empty)
