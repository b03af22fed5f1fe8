"""The pieces of MCAP's binary layout that both the writer and the reader pack or parse by hand."""

import struct

MAGIC = b"\x89MCAP0\r\n"
"""The bytes a file starts and ends with."""
CHUNK_HEAD = struct.Struct("<QQQII")
"""A Chunk record's start time, end time, uncompressed size, uncompressed CRC, compression name length."""
