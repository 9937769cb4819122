"""Q states created per learning decision: the paper's state against the locality state.

    python benchmarks/bench_states.py [--uavs 200] [--episodes 3] [--steps 100]

N UAVs on the paper's dynamic_even_rw (1 km^2, 400 devices), with the broadcast range
infinite (the paper's) or 400 m, and ``learning.neighbour_state`` "all" (one distance bin per
other UAV) or "locality" (a count per distance bin of the UAVs within range): a table of the
states the Q tables hold after the learning episodes, per learning decision.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from uavbs_des.models.config import load_scenario
from uavbs_des.run import run

PAPER = Path(__file__).resolve().parents[1] / "scenarios/paper/dynamic_even_rw.toml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--uavs", type=int, default=200)
    ap.add_argument("--episodes", type=int, default=3, help="learning episodes (plus 1 evaluation episode)")
    ap.add_argument("--steps", type=int, default=100, help="decisions per agent per episode")
    args = ap.parse_args()
    base = [f"uavs.count={args.uavs}", f"learning.episodes={args.episodes}", "learning.eval_episodes=1",
            f"learning.max_steps={args.steps}"]  # fmt: skip
    print(f"{args.uavs} UAVs on {PAPER.name}, {args.episodes} learning episodes of {args.steps} steps")
    print("| state | broadcast range m | learning decisions | Q states | per decision | CPU s |")
    print("|---|---|---:|---:|---:|---:|")
    for state in ("all", "locality"):
        for range_m in ("inf", "400.0"):
            s = load_scenario(
                str(PAPER), [*base, f'learning.neighbour_state="{state}"', f"broadcast.range_m={range_m}"]
            )
            t = time.process_time()
            result = run(s)
            cpu = time.process_time() - t
            learn = sum(a["steps"] for a in result.agent_rows if a["phase"] == "learn")
            states = sum(len(p.q) for p in result.policies)
            print(f"| {state} | {range_m} | {learn} | {states} | {states / learn:.3f} | {cpu:.1f} |", flush=True)


if __name__ == "__main__":
    main()
