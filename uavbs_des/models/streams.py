"""Independent random streams derived from one run seed by stable keys.

Every actor asks for its stream by a key such as ``("uav", 2, "policy")`` or
``("device", 17, "mobility", episode)``. The key is hashed to integers that become the
``spawn_key`` of a :class:`numpy.random.SeedSequence`, so a stream depends only on (seed, key):
adding an actor does not shift the others, and worker processes give the same numbers.

:class:`StreamFamily` is the streams of many indices under one key (a stream per device): the
same numbers, seeded and drawn on arrays instead of a generator object each.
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


# --- a family of streams, seeded and drawn on arrays ------------------------------------------
#
# numpy's SeedSequence (pool of 4 words) and PCG64 (XSL-RR 128/64), written out on arrays of
# streams so that a family of thousands of streams is seeded and drawn by a few numpy calls
# instead of a generator object each; the constants and steps are numpy's
# (numpy/random/bit_generator.pyx, numpy/random/src/pcg64/pcg64.h), and the tests compare
# every word with numpy's own objects.

_POOL = 4
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_M32 = 0xFFFFFFFF
_PCG_MULT = 0x2360ED051FC65DA44385DF649FCCF645
_PCG_MULT_LIMBS = tuple((_PCG_MULT >> (32 * k)) & _M32 for k in range(4))
_U32 = np.uint32
_TWO_M53 = 1.0 / 9007199254740992.0  # numpy's next_double: (next64 >> 11) * 2^-53


def _int_words(n: int) -> list[int]:
    """numpy's coercion of a non-negative int to 32-bit words (least significant first)."""
    if n < 0:
        raise ValueError(f"seed must be non-negative, got {n}")
    words = [n & _M32]
    n >>= 32
    while n:
        words.append(n & _M32)
        n >>= 32
    return words


def _hashmix(value, const: list[int]):
    """SeedSequence's hashmix of a word: a Python int (a word every stream shares, hashed
    once) or a (K,) uint32 array (a word per stream)."""
    c = const[0]
    const[0] = (c * _MULT_A) & _M32
    if isinstance(value, int):
        value = ((value ^ c) * const[0]) & _M32
        return value ^ (value >> 16)
    value = value ^ _U32(c)
    value = value * _U32(const[0])
    return value ^ (value >> _U32(16))


def _mix(x, y):
    """SeedSequence's mix of two words, each a Python int or a (K,) uint32 array."""
    if isinstance(x, int) and isinstance(y, int):
        r = (_MIX_L * x - _MIX_R * y) & _M32
        return r ^ (r >> 16)
    # A shared word enters as a uint32 scalar, products of arrays wrap modulo 2^32 as numpy's do.
    lx = _U32(_MIX_L * x & _M32) if isinstance(x, int) else _U32(_MIX_L) * x
    ry = _U32(_MIX_R * y & _M32) if isinstance(y, int) else _U32(_MIX_R) * y
    r = lx - ry
    return r ^ (r >> _U32(16))


def _pool(entropy: list, k: int) -> list[np.ndarray]:
    """SeedSequence.mix_entropy of the word columns ``entropy`` (each a Python int shared by
    the K streams, or a (K,) uint32 array), as (K,) uint32 columns: the shared words are
    mixed once, as Python ints, until the first word per stream."""
    const = [_INIT_A]
    mixer = [_hashmix(entropy[i] if i < len(entropy) else 0, const) for i in range(_POOL)]
    for src in range(_POOL):
        for dst in range(_POOL):
            if src != dst:
                mixer[dst] = _mix(mixer[dst], _hashmix(mixer[src], const))
    for src in range(_POOL, len(entropy)):
        for dst in range(_POOL):
            mixer[dst] = _mix(mixer[dst], _hashmix(entropy[src], const))
    return [np.full(k, m, dtype=_U32) if isinstance(m, int) else m for m in mixer]


def _state_words(pool: list[np.ndarray], n_words: int) -> list[np.ndarray]:
    """SeedSequence.generate_state(n_words, uint32) of every pool: (K,) uint64 columns."""
    const, out = _INIT_B, []
    for i in range(n_words):
        v = pool[i % _POOL] ^ _U32(const)
        const = (const * _MULT_B) & _M32
        v = v * _U32(const)
        out.append((v ^ (v >> _U32(16))).astype(np.uint64))
    return out


def _limbs(hi64: np.ndarray, lo64: np.ndarray) -> list[np.ndarray]:
    """A 128-bit number (hi64, lo64) as four 32-bit limbs in uint64, least significant first."""
    m = np.uint64(_M32)
    s = np.uint64(32)
    return [lo64 & m, lo64 >> s, hi64 & m, hi64 >> s]


def _carry(acc: list[np.ndarray]) -> list[np.ndarray]:
    """Normalise limb sums (each < 2^64) to 32-bit limbs, modulo 2^128."""
    m, s = np.uint64(_M32), np.uint64(32)
    out, carry = [], np.uint64(0)
    for a in acc:
        a = a + carry
        out.append(a & m)
        carry = a >> s
    return out


def _step(state: list[np.ndarray], inc: list[np.ndarray]) -> list[np.ndarray]:
    """One PCG64 step on limbs: state * MULT + inc modulo 2^128."""
    m, s = np.uint64(_M32), np.uint64(32)
    acc = [inc[k].copy() for k in range(4)]
    for i in range(4):
        for j in range(4 - i):
            p = state[i] * np.uint64(_PCG_MULT_LIMBS[j])  # < 2^64: both factors < 2^32
            acc[i + j] += p & m
            if i + j + 1 < 4:
                acc[i + j + 1] += p >> s
    return _carry(acc)  # each sum < 9 * 2^32, so no limb sum overflows


def _output(state: list[np.ndarray]) -> np.ndarray:
    """PCG64's XSL-RR output of states (limbs): rotr64(hi ^ lo, state >> 122)."""
    s = np.uint64(32)
    hi = state[2] | (state[3] << s)
    lo = state[0] | (state[1] << s)
    x = hi ^ lo
    rot = state[3] >> np.uint64(26)
    return (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))


def _as_ints(limbs: list[np.ndarray]) -> list[int]:
    """128-bit numbers from their four 32-bit limbs (least significant first), as Python ints."""
    a, b, c, d = (x.tolist() for x in limbs)
    return [w | x << 32 | y << 64 | z << 96 for w, x, y, z in zip(a, b, c, d, strict=True)]


def _index_words(indices) -> np.ndarray:
    """The index words of a family as a (K,) uint32 array, checked as :func:`_key_words`
    checks one key part (ints in [0, 2**32), no bools)."""
    values = list(indices)
    for i in values:
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)):
            raise TypeError(f"stream key parts are int or str, got {i!r}")
    try:
        out = np.array(values, dtype=np.int64) if values else np.zeros(0, dtype=np.int64)
    except OverflowError:
        out = None
    if out is None or (len(out) and not (0 <= out.min() and out.max() < 2**32)):
        bad = next(i for i in values if not 0 <= i < 2**32)
        raise ValueError(f"stream key integers must be in [0, 2**32), got {bad}")
    return out.astype(_U32)


class StreamFamily:
    """The streams ``stream(seed, *head, i, *tail)`` of many indices ``i``, seeded and drawn
    together on arrays: ``family.random(k)[r]`` is ``stream(seed, *head, indices[r],
    *tail).random(k)``, bit for bit, and successive calls go on along each stream.

    It is also a sequence of :class:`numpy.random.Generator` (``family[r]``, iteration), for
    code that needs the generator objects: they are made when first asked for, at the streams'
    current positions, and from then on the family draws through them.

    Args:
        seed: The run seed.
        head: The key parts before the index.
        indices: The indices (ints in [0, 2**32)).
        tail: The key parts after the index.
    """

    def __init__(self, seed: int, head: tuple[int | str, ...], indices, tail: tuple[int | str, ...] = ()) -> None:
        self.seed, self.head, self.tail = seed, head, tail
        index = _index_words(indices)
        self.indices = index.tolist()
        k = len(index)
        run = _int_words(seed)
        run += [0] * max(0, _POOL - len(run))  # numpy pads the run entropy when there is a spawn key
        words: list = list(run)  # the words every stream shares are Python ints, the index an array
        words += [w for part in head for w in _key_words(part)]
        words += [_INT, index]
        words += [w for part in tail for w in _key_words(part)]
        sw = _state_words(_pool(words, k), 8)
        s = np.uint64(32)
        v = [sw[2 * i] | (sw[2 * i + 1] << s) for i in range(4)]  # generate_state(4, uint64)
        # pcg64_set_seed: initstate = (v0, v1), initseq = (v2, v3) as (high, low) words.
        seq = _limbs(v[2], v[3])
        one = np.uint64(1)
        self._inc = _carry([(seq[0] << one) | one] + [seq[j] << one for j in (1, 2, 3)])  # (initseq << 1) | 1
        zero = [np.zeros(k, dtype=np.uint64) for _ in range(4)]
        state = _step(zero, self._inc)
        init = _limbs(v[0], v[1])
        state = _carry([state[j] + init[j] for j in range(4)])
        self._state = _step(state, self._inc)
        self._generators: list[np.random.Generator] | None = None

    def __len__(self) -> int:
        return len(self.indices)

    def random(self, n: int) -> np.ndarray:
        """The next ``n`` uniform doubles in [0, 1) of every stream, shape (len, n)."""
        if self._generators is not None:
            return np.array([g.random(n) for g in self._generators]).reshape(len(self), n)
        out = np.empty((len(self), n))
        for c in range(n):
            self._state = _step(self._state, self._inc)
            out[:, c] = (_output(self._state) >> np.uint64(11)).astype(np.float64) * _TWO_M53
        return out

    def generators(self) -> list[np.random.Generator]:
        """The streams as generator objects, at their current positions (made once)."""
        if self._generators is None:
            gens = []
            # Any seed: the state is overwritten. A SeedSequence made once seeds faster than none
            # (which reads the OS's entropy) or an int (hashed each time).
            placeholder = np.random.SeedSequence(0)
            states, incs = (_as_ints(limbs) for limbs in (self._state, self._inc))
            for state, incr in zip(states, incs, strict=True):
                bg = np.random.PCG64(placeholder)
                # Only doubles were drawn on arrays, so no spare 32-bit half is buffered.
                fresh = {"state": {"state": state, "inc": incr}, "has_uint32": 0, "uinteger": 0}
                bg.state = {"bit_generator": "PCG64", **fresh}
                gens.append(np.random.Generator(bg))
            self._generators = gens
        return self._generators

    def __getitem__(self, r: int) -> np.random.Generator:
        return self.generators()[r]

    def __iter__(self):
        return iter(self.generators())


class FamilyRows:
    """The streams of a :class:`StreamFamily` read one at a time, drawn ahead on arrays.

    ``rows[r].uniform(low, high)`` is stream r's next ``Generator.uniform(low, high)`` (a
    float, bit for bit: numpy's ``low + (high - low) * next_double``), and ``rows[r].random()``
    its next ``Generator.random()``. The doubles are drawn for every stream at once, ``block`` at
    a time, when one stream has used up its share: each stream's numbers come in its own order
    whoever reads first, so the rows can be read at any pace without a Generator object each.

    Args:
        family: The streams, at their current positions (nothing drawn from them since).
        block: Doubles drawn per stream at a time.
    """

    def __init__(self, family: StreamFamily, block: int = 16) -> None:
        self._family, self._block = family, block
        self._base = 0  # absolute position of the buffer's first column
        self._buf = np.zeros((len(family), 0))
        self._pos = [0] * len(family)  # absolute position of each stream's next double
        self._rows = [_Row(self, r) for r in range(len(family))]

    def __len__(self) -> int:
        return len(self._rows)

    def __getitem__(self, r: int) -> _Row:
        return self._rows[r]

    def __iter__(self):
        return iter(self._rows)

    def next_double(self, r: int) -> float:
        """Stream r's next uniform double in [0, 1)."""
        at = self._pos[r] - self._base
        if at >= self._buf.shape[1]:
            keep = min(self._pos) - self._base  # columns every stream is past are dropped
            self._buf = np.concatenate([self._buf[:, keep:], self._family.random(self._block)], axis=1)
            self._base += keep
            at -= keep
        self._pos[r] += 1
        return float(self._buf[r, at])


class _Row:
    """One stream of :class:`FamilyRows`: the draws of a Generator that models may ask for."""

    __slots__ = ("_rows", "_r")

    def __init__(self, rows: FamilyRows, r: int) -> None:
        self._rows, self._r = rows, r

    def random(self) -> float:
        return self._rows.next_double(self._r)

    def uniform(self, low: float = 0.0, high: float = 1.0) -> float:
        low, high = float(low), float(high)
        return low + (high - low) * self._rows.next_double(self._r)
