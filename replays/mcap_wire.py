"""The pieces of MCAP's binary layout that both the writer and the reader pack or parse by hand."""

import struct

MAGIC = b"\x89MCAP0\r\n"
"""The bytes a file starts and ends with."""
CHUNK_HEAD = struct.Struct("<QQQII")
"""A Chunk record's start time, end time, uncompressed size, uncompressed CRC, compression name length."""
RECORD_HEAD = struct.Struct("<BQ")
"""A record's opcode and body length."""
_U32 = struct.Struct("<I")


def read_profile(start: bytes) -> str | None:
    """The profile named by the Header record that follows the magic at the start of a file's
    bytes (`start`: its first bytes, a few hundred suffice), or None when it is not there intact."""
    at = len(MAGIC)
    if len(start) < at + RECORD_HEAD.size + _U32.size:
        return None
    opcode, length = RECORD_HEAD.unpack_from(start, at)
    (size,) = _U32.unpack_from(start, at + RECORD_HEAD.size)
    begin = at + RECORD_HEAD.size + _U32.size
    if opcode != 0x01 or size + _U32.size > length or begin + size > len(start):
        return None
    try:
        return start[begin:begin + size].decode()
    except UnicodeDecodeError:
        return None
