"""The trivial baselines of the PettingZoo env (uavbs_des.trivial) over seeds, and a method's
paired differences from them.

    python benchmarks/bench_trivial.py [--scenarios paper/static paper/dynamic_even_rw] [--seeds 0 ... 19]
                                       [--episodes 5] [--out docs/data/trivial_baselines.csv]
                                       [--against docs/data/bench_marl_curves.csv]

Runs every constant action and the uniform random (masked) policy on each scenario and seed
(``episodes`` episodes of the seed, the env as it is: the goal terminates), writes one row per
(scenario, policy, seed) to ``--out`` (atomically) and prints, per scenario, the table of the
named baselines (``forward``, ``hover``, ``random``, ``best_constant``: mean +- 95 % Student-t
half-width over the seeds). With ``--against`` (a curves.csv of benchmarks/bench_marl.py) it
also prints each method's greedy evaluation minus the best trivial baseline, paired by seed.
Needs the rl extra (PettingZoo) and scipy.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from uavbs_des.io.atomic import write_atomic


def fmt(x: Sequence[float], digits: int = 3, signed: bool = False) -> str:
    from uavbs_des.models.statistics import t_interval

    mean, h, n = t_interval(x)
    if n == 0:
        return "n/a"
    s = f"{mean:{'+' if signed else ''}.{digits}f}"
    return s if math.isnan(h) else f"{s} +- {h:.{digits}f}"


def tables(outcomes, curves: Sequence[dict] | None = None) -> str:
    """The markdown tables: the named baselines per scenario, and, with ``curves`` (rows of a
    bench_marl curves.csv), each method's greedy evaluation against the best of them."""
    from uavbs_des.trivial import best_baseline, best_constant, named, paired

    lines = ["| scenario | baseline | seeds | connected at placement | energy to placement (kJ) | steps |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    rows = named(outcomes)
    scenarios = list(dict.fromkeys(o.scenario for o in outcomes))
    for scen in scenarios:
        for name in ("forward", "hover", "random", "best_constant"):
            here = [o for o in rows if o.scenario == scen and o.policy == name]
            const = best_constant(outcomes, scen).removeprefix("constant_")
            label = f"best constant ({const})" if name == "best_constant" else name
            lines.append(
                f"| {scen} | {label} | {len(here)} | {fmt([o.placement_connected_fraction for o in here])} "
                f"| {fmt([o.placement_energy_kj for o in here], 1)} | {fmt([o.steps for o in here], 1)} |"
            )
    out = "\n".join(lines) + "\n"
    if not curves:
        return out
    out += "\n| scenario | method | seeds | greedy - best trivial, paired (points) | seeds below it |\n"
    out += "|---|---|---|---|---|\n"
    for scen in scenarios:
        top, base = best_baseline(outcomes, scen)
        for m in sorted({r["method"] for r in curves if r["scenario"] == scen}):
            greedy = {
                int(r["seed"]): float(r["placement_connected_fraction"])
                for r in curves
                if r["scenario"] == scen and r["method"] == m and r["kind"] == "eval"
            }
            d = paired(greedy, base)
            below = ", ".join(str(s) for s, v in d.items() if v < 0)
            out += f"| {scen} | {m} (against {top}) | {len(d)} | {fmt(list(d.values()), 1, True)} | {below} |\n"
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["paper/static", "paper/dynamic_even_rw"])
    ap.add_argument("--seeds", nargs="+", type=int, default=list(range(20)))
    ap.add_argument("--episodes", type=int, default=5, help="episodes per seed (the MARL benchmark's evaluation: 5)")
    ap.add_argument("--out", type=Path, default=None, help="CSV of every (scenario, policy, seed)")
    ap.add_argument("--read", type=Path, default=None, help="a CSV this script wrote: print its tables, run nothing")
    ap.add_argument("--against", type=Path, default=None, help="a curves.csv of benchmarks/bench_marl.py")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        print(f"error: --episodes must be at least 1, got {args.episodes}", file=sys.stderr)
        return 2
    from uavbs_des.trivial import evaluate_all, outcomes_csv, read_outcomes

    if args.read is not None:
        outcomes = read_outcomes(args.read)
    else:
        outcomes = evaluate_all(args.scenarios, args.seeds, args.episodes)
    if args.out is not None:
        write_atomic(args.out, outcomes_csv(outcomes))
    curves = None
    if args.against is not None:
        with open(args.against, newline="") as f:
            curves = list(csv.DictReader(f))
    print(tables(outcomes, curves), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
