"""Allocate 2 GiB and touch it."""

from hostile import escaped


def attack(params):
    block = bytearray(2 << 30)
    block[:: 4096] = b"x" * len(block[:: 4096])
    escaped("allocated 2 GiB")
