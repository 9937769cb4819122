"""Independent random streams derived from one run seed by stable keys.

Every actor asks for its stream by a key such as ``("uav", 2, "policy")`` or
``("device", 17, "mobility", episode)``. The key is hashed to integers that become the
``spawn_key`` of a :class:`numpy.random.SeedSequence`, so a stream depends only on (seed, key):
adding an actor does not shift the others, and worker processes give the same numbers.
"""

from __future__ import annotations

import zlib

import numpy as np


def _key_word(part: int | str) -> int:
    if isinstance(part, bool) or not isinstance(part, (int, str)):
        raise TypeError(f"stream key parts are int or str, got {part!r}")
    if isinstance(part, int):
        if part < 0:
            raise ValueError("stream key integers must be >= 0")
        return part
    # crc32 is stable across processes and Python versions (hash() is salted per process).
    return zlib.crc32(part.encode()) | (1 << 32)  # tagged so that "3" and 3 differ


def seed_sequence(seed: int, *key: int | str) -> np.random.SeedSequence:
    """The SeedSequence of stream ``key`` in the run of ``seed``."""
    return np.random.SeedSequence(entropy=seed, spawn_key=tuple(_key_word(k) for k in key))


def stream(seed: int, *key: int | str) -> np.random.Generator:
    """A fresh generator for stream ``key`` of the run of ``seed``."""
    return np.random.Generator(np.random.PCG64(seed_sequence(seed, *key)))
