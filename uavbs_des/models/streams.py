"""Independent random streams derived from one run seed by stable keys.

Every actor asks for its stream by a key such as ``("uav", 2, "policy")`` or
``("device", 17, "mobility", episode)``. The key is hashed to integers that become the
``spawn_key`` of a :class:`numpy.random.SeedSequence`, so a stream depends only on (seed, key):
adding an actor does not shift the others, and worker processes give the same numbers.
"""

from __future__ import annotations

import zlib

import numpy as np

_INT, _STR = 0, 1


def _key_words(part: int | str) -> tuple[int, int]:
    """Two 32-bit words per key part, (type tag, value), so that no two keys share a stream."""
    if isinstance(part, (bool, np.bool_)) or not isinstance(part, (int, np.integer, str)):
        raise TypeError(f"stream key parts are int or str, got {part!r}")
    if isinstance(part, str):
        # crc32 is stable across processes and Python versions (hash() is salted per process).
        return (_STR, zlib.crc32(part.encode()))
    if not 0 <= part < 2**32:
        raise ValueError(f"stream key integers must be in [0, 2**32), got {part}")
    return (_INT, int(part))


def seed_sequence(seed: int, *key: int | str) -> np.random.SeedSequence:
    """The SeedSequence of stream ``key`` in the run of ``seed``."""
    return np.random.SeedSequence(entropy=seed, spawn_key=tuple(w for k in key for w in _key_words(k)))


def stream(seed: int, *key: int | str) -> np.random.Generator:
    """A fresh generator for stream ``key`` of the run of ``seed``."""
    return np.random.Generator(np.random.PCG64(seed_sequence(seed, *key)))


def streams(
    seed: int, head: tuple[int | str, ...], indices, tail: tuple[int | str, ...] = ()
) -> list[np.random.Generator]:
    """``[stream(seed, *head, i, *tail) for i in indices]``, the same generators, made faster by
    hashing the fixed key parts once (episode setup makes one per mobile device)."""
    pre = tuple(w for k in head for w in _key_words(k))
    post = tuple(w for k in tail for w in _key_words(k))
    out = []
    for i in indices:
        words = (*pre, *_key_words(i), *post)
        out.append(np.random.Generator(np.random.PCG64(np.random.SeedSequence(entropy=seed, spawn_key=words))))
    return out
