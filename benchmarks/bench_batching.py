"""What stepping the agents due at one instant together on arrays would save, against N.

    python benchmarks/bench_batching.py [--uavs 4 16 64 256] [--repeat 7]

The route issue 24 names for the paper's size is to step every agent due at one instant in one
go, on arrays, instead of one Python step per agent. This times two of the per-agent pieces of
a decision both ways, in one process, interleaved, best of ``--repeat``:

* **flight** -- the UAV's next position (a step along the action, clipped to the area and the
  altitude band) and the leg's time: ``actors/uav.py``'s ``_fly`` does it per agent on Python
  floats; batched, it is ``np.minimum(np.maximum(P + U * step, lo), hi)`` and a row norm for
  all N.
* **local total** -- Eq. 8's cooperative sum of the neighbour scores held within the
  cooperation range (``uavbs_des.models.reward.flying_total``) for every agent, per agent as
  the actor calls it against one masked sum over an N x (N - 1) array.

Prints microseconds per instant and per agent decision for each, and the ratio per agent /
batched: above 1, batching saves. CPU time (``time.process_time``); compare ratios within a run.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np

from uavbs_des.models.policy import ACTION_UNIT
from uavbs_des.models.reward import flying_total

UNITS = ACTION_UNIT.tolist()  # the actions' unit moves as Python floats, as actors/uav.py has them


def best_us(fn: Callable[[], object], number: int, repeat: int) -> float:
    """Best CPU microseconds per call over ``repeat`` rounds of ``number`` calls."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.process_time()
        for _ in range(number):
            fn()
        best = min(best, (time.process_time() - t0) / number)
    return best * 1e6


def cases(n: int, seed: int = 0) -> dict[str, tuple[Callable[[], object], Callable[[], object]]]:
    """(per agent, batched) callables of one instant's work for ``n`` agents."""
    rng = np.random.default_rng(seed)
    side, lo_z, hi_z, step_h, step_v, speed = 1000.0, 100.0, 300.0, 20.0, 10.0, 10.0
    pos = np.column_stack([rng.uniform(0, side, n), rng.uniform(0, side, n), rng.uniform(lo_z, hi_z, n)])
    acts = rng.integers(0, len(UNITS), n)
    box = ((0.0, side), (0.0, side), (lo_z, hi_z))
    pos_l, units = pos.tolist(), [UNITS[a] for a in acts.tolist()]

    def flight_each():
        out = []
        for p, u in zip(pos_l, units, strict=True):
            step = step_v if u[2] else step_h
            target = [min(max(a + b * step, lo), hi) for a, b, (lo, hi) in zip(p, u, box, strict=True)]
            out.append(math.dist(target, p) / speed)
        return out

    unit_a = np.array(units, dtype=float)
    step_a = np.where(unit_a[:, 2] != 0, step_v, step_h)[:, None]
    lo_a, hi_a = np.array([b[0] for b in box]), np.array([b[1] for b in box])

    def flight_batched():
        target = np.minimum(np.maximum(pos + unit_a * step_a, lo_a), hi_a)
        return np.sqrt(((target - pos) ** 2).sum(axis=1)) / speed

    dist = np.sqrt(((pos[:, None, :] - pos[None, :, :]) ** 2).sum(axis=2))
    others = [np.array([j for j in range(n) if j != i]) for i in range(n)]
    scores = rng.integers(0, 150, n).astype(float)
    held = [np.where(rng.random(n - 1) < 0.9, scores[o], np.nan) for o in others]
    d_o = [dist[i, o] for i, o in enumerate(others)]
    range_m = 600.0
    d_all, h_all = np.array(d_o).reshape(n, n - 1), np.array(held).reshape(n, n - 1)

    def total_each():
        return [flying_total(d, h, range_m) for d, h in zip(d_o, held, strict=True)]

    def total_batched():
        return np.where((d_all <= range_m) & (h_all == h_all), h_all, 0.0).sum(axis=1)

    np.testing.assert_allclose(flight_each(), flight_batched())  # the same numbers both ways
    np.testing.assert_allclose(total_each(), total_batched())
    return {"flight": (flight_each, flight_batched), "local total": (total_each, total_batched)}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--uavs", nargs="+", type=int, default=[4, 16, 64, 256])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)
    print("| N | piece | per agent (us / instant) | batched (us / instant) | per agent / batched |")
    print("|---:|---|---:|---:|---:|")
    for n in args.uavs:
        for name, (each, batched) in cases(n).items():
            number = max(20, 20_000 // n)
            a, b = best_us(each, number, args.repeat), best_us(batched, number, args.repeat)
            print(f"| {n} | {name} | {a:.1f} | {b:.1f} | {a / b:.2f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
