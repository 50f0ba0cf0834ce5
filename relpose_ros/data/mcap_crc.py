"""MCAP integrity: add the optional CRC-32s to a file written without them, and verify them.

rosbags writes chunk, data-section and summary CRCs as 0 ("not computed"), so a corrupt byte in
message data would be read back silently. add_crcs() fills them in place after writing:
each Chunk's uncompressed_crc (CRC of its uncompressed records, uncompressed chunks only), the
DataEnd data_section_crc (all bytes from the file start up to the DataEnd record) and the Footer
summary_crc (from the summary start through the footer's summary_offset_start field).
verify_crcs() checks the last two (rosbags checks the chunk CRCs itself when it reads a chunk).
Record layout: opcode u8, content length u64 little-endian, content.
"""
from __future__ import annotations

import struct
from binascii import crc32
from dataclasses import dataclass
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"
OP_CHUNK, OP_DATA_END, OP_FOOTER = 0x06, 0x0F, 0x02
_FOOTER_LEN = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, summary_crc


class McapCorrupt(ValueError):
    """The file does not match its CRCs or its record structure."""


@dataclass(frozen=True)
class CrcReport:
    data_crc: bool  # the data section had a CRC (and it matched)
    summary_crc: bool


def _records(fh, size: int):
    """(opcode, record offset, content offset, content length) of the data section, DataEnd included."""
    pos = len(MAGIC)
    while pos + 9 <= size:
        fh.seek(pos)
        op, length = struct.unpack("<BQ", fh.read(9))
        if pos + 9 + length > size:
            raise McapCorrupt(f"record at byte {pos} (opcode 0x{op:02x}) runs past the end of the file")
        yield op, pos, pos + 9, length
        if op == OP_DATA_END:
            return
        pos += 9 + length
    raise McapCorrupt("no DataEnd record")


def _crc_range(fh, start: int, stop: int) -> int:
    fh.seek(start)
    crc, left = 0, stop - start
    while left > 0:
        block = fh.read(min(left, 1 << 20))
        if not block:
            raise McapCorrupt("file shorter than its records")
        crc, left = crc32(block, crc), left - len(block)
    return crc


def _chunk_crc_field(fh, content: int):
    """(offset of uncompressed_crc, compression, offset and length of the records) of a Chunk."""
    fh.seek(content + 24)
    crc_at = content + 24
    (_crc, clen) = struct.unpack("<II", fh.read(8))
    compression = fh.read(clen).decode("utf-8", "replace")
    (rlen,) = struct.unpack("<Q", fh.read(8))
    return crc_at, compression, content + 24 + 4 + 4 + clen + 8, rlen


def _footer(fh, size: int):
    fh.seek(size - len(MAGIC) - _FOOTER_LEN)
    op, _length, summary_start, _offset_start, crc = struct.unpack("<BQQQI", fh.read(_FOOTER_LEN))
    if op != OP_FOOTER or fh.read(len(MAGIC)) != MAGIC:
        raise McapCorrupt("no footer / trailing magic")
    return summary_start, crc, size - len(MAGIC) - 4


def add_crcs(path) -> None:
    """Fill in chunk, data-section and summary CRCs of an MCAP file written without them."""
    path = Path(path)
    size = path.stat().st_size
    with open(path, "r+b") as fh:
        data_end = None
        for op, pos, content, _length in list(_records(fh, size)):
            if op == OP_CHUNK:
                crc_at, compression, rstart, rlen = _chunk_crc_field(fh, content)
                if compression == "":
                    crc = _crc_range(fh, rstart, rstart + rlen)
                    fh.seek(crc_at)
                    fh.write(struct.pack("<I", crc))
            elif op == OP_DATA_END:
                data_end = pos
        fh.seek(data_end + 9)
        crc = _crc_range(fh, 0, data_end)
        fh.seek(data_end + 9)
        fh.write(struct.pack("<I", crc))
        summary_start, _, crc_at = _footer(fh, size)
        if summary_start:
            crc = _crc_range(fh, summary_start, crc_at)
            fh.seek(crc_at)
            fh.write(struct.pack("<I", crc))


def verify_crcs(path) -> CrcReport:
    """McapCorrupt when the data-section or summary CRC (where present) does not match."""
    path = Path(path)
    size = path.stat().st_size
    with open(path, "rb") as fh:
        if fh.read(len(MAGIC)) != MAGIC:
            raise McapCorrupt("not an MCAP file (bad magic)")
        summary_start, summary_crc, crc_at = _footer(fh, size)
        data_end = [pos for op, pos, _, _ in _records(fh, size) if op == OP_DATA_END][0]
        fh.seek(data_end + 9)
        (data_crc,) = struct.unpack("<I", fh.read(4))
        if data_crc and _crc_range(fh, 0, data_end) != data_crc:
            raise McapCorrupt("data section CRC mismatch: the file is corrupt")
        if summary_crc and summary_start and _crc_range(fh, summary_start, crc_at) != summary_crc:
            raise McapCorrupt("summary section CRC mismatch: the file is corrupt")
    return CrcReport(bool(data_crc), bool(summary_crc and summary_start))
