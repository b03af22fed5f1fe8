"""MCAP's binary layout as the writer packs it and the reader parses it: the record layouts both share.

The layouts are the MCAP specification's; the tests read every file with the real `mcap` reader,
CRCs checked, and compare every record the writer packs with the `mcap` package's record classes.
"""

import struct

MAGIC = b"\x89MCAP0\r\n"
"""The bytes a file starts and ends with."""
RECORD_HEAD = struct.Struct("<BQ")
"""Every record's opcode and body length."""
MESSAGE_HEAD = struct.Struct("<HIQQ")
"""A Message record's channel id, sequence, log time and publish time (its data follows)."""
MESSAGE_RECORD_HEAD = struct.Struct("<BQHIQQ")
"""`RECORD_HEAD` then `MESSAGE_HEAD`, packed at once."""
MESSAGE_OVERHEAD = MESSAGE_HEAD.size
"""A Message record's body length less its data."""
CHUNK_HEAD = struct.Struct("<QQQII")
"""A Chunk record's start time, end time, uncompressed size, uncompressed CRC, compression name length."""
INDEX_ENTRY = struct.Struct("<HQ")
"""A (channel id, u64) pair of a chunk index's offsets or the statistics' message counts."""
STATISTICS_HEAD = struct.Struct("<QHIIIIQQ")
"""A Statistics record's counts and times, before its per-channel message counts."""
DATA_END = struct.Struct("<BQI")
"""A DataEnd record: opcode, length (4), the data section's CRC."""
FOOTER_HEAD = struct.Struct("<BQQQ")
"""A Footer record up to its CRC: opcode, length (20), summary start, summary offset start."""
FOOTER = struct.Struct("<BQQQI")
"""A Footer record: `FOOTER_HEAD` and the CRC of the summary and that head."""
U32 = struct.Struct("<I")
U64 = struct.Struct("<Q")
