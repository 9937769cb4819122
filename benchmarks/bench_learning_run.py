"""A learning run at swarm size, episode by episode: decisions, CPU and wall time, Q states and
the process's peak memory.

    python benchmarks/bench_learning_run.py [--uavs 200] [--devices 100000] [--episodes 100]
                                            [--state locality|all] [--steps 1500]
                                            [--set KEY=VALUE ...]

The swarm cases of bench_decisions.py (grid start, paper's density, half mobile, 2 km range),
one row per episode as it ends. Episodes end at placement under the base scenario's goal rule
(``cap_or_plateau``); ``--set learning.goal=none`` makes them full length (the batteries end
them, about 284 steps), the most decisions and Q states a run can make.
"""

from __future__ import annotations

import argparse
import resource
import time

from bench_decisions import PAPER, ROOT, scale_overrides

from uavbs_des.models.config import load_scenario
from uavbs_des.run import make_policies, run_episode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--uavs", type=int, default=200)
    ap.add_argument("--devices", type=int, default=100_000)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--steps", type=int, default=1500, help="most decisions per agent per episode")
    ap.add_argument("--state", choices=("locality", "all"), default="locality")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a scenario override, last")
    args = ap.parse_args()
    overrides = [f"learning.episodes={args.episodes}", "learning.eval_episodes=1"]
    overrides += scale_overrides(args.uavs, args.devices, args.steps, args.state == "locality") + args.set
    s = load_scenario(str(ROOT / PAPER), overrides)
    policies = make_policies(s, s["seed"])
    goal = s["learning.goal"]
    print(
        f"{args.uavs} UAVs x {args.devices} devices, {args.episodes} learning episodes, {args.state} state, goal {goal}"
    )
    print("| episode | decisions | CPU s | wall s | decisions/CPU-s | Q states | peak RSS MiB |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for ep in range(args.episodes):
        cpu, wall = time.process_time(), time.perf_counter()
        world = run_episode(s, s["seed"], ep, policies, True)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
        n = sum(u.record.steps for u in world.uavs)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        states = sum(len(p.q) for p in policies)
        print(f"| {ep} | {n} | {cpu:.1f} | {wall:.1f} | {n / cpu:.0f} | {states} | {rss:.0f} |", flush=True)


if __name__ == "__main__":
    main()
