"""Agent decisions per second and peak memory of the DES, beside a plain synchronous loop.

    python benchmarks/bench_decisions.py [--scenario scenarios/paper/dynamic_even_rw.toml]
                                         [--episodes 3] [--repeat 3]

The DES figure is the run API on the scenario (learning and evaluation episodes, all actors,
monitor included). The reference is a plain synchronous numpy loop doing the same work per
step -- the same models (association, Zeng power, DQLSI policy, Eq. 8 reward, the network
samples), devices moved vectorised every step, every agent's score shared instantly -- but no
SimPy, no channel, no batteries that die mid-step. Both run in the same process, one after the other, so their ratio
is what to compare across machines; the absolute numbers depend on the machine's load.
"""

from __future__ import annotations

import argparse
import gc
import math
import resource
import time
import tracemalloc
from pathlib import Path

import numpy as np

from actors.world import initial_devices, radio_params, rotor_params, start_positions
from uavbs_des.channel import area_covered_km2, associate, connection_scores, coverage_grid
from uavbs_des.config import load_scenario
from uavbs_des.energy import propulsion_power
from uavbs_des.metrics import connected_fraction, jain_fairness
from uavbs_des.policy import ACTION_UNIT, Observation
from uavbs_des.reward import dqlsi_reward
from uavbs_des.run import make_policies, run
from uavbs_des.streams import stream

ROOT = Path(__file__).resolve().parents[1]


def des(scenario) -> tuple[int, float]:
    t = time.perf_counter()
    result = run(scenario)
    dt = time.perf_counter() - t
    return sum(r["steps"] for r in result.agent_rows), dt


def plain_loop(scenario) -> tuple[int, float]:
    """The same work as a synchronous loop; returns (decisions, seconds)."""
    s, seed = scenario, scenario["seed"]
    radio, rotor = radio_params(s), rotor_params(s)
    p_move, p_hover = float(propulsion_power(s["uavs.speed_mps"], rotor)), float(propulsion_power(0.0, rotor))
    n = s["uavs.count"]
    lower = np.array([0.0, 0.0, s["uavs.altitude_min_m"]])
    upper = np.array([s["area.width_m"], s["area.height_m"], s["uavs.altitude_max_m"]])
    size = upper[:2]
    static_xy, mobile_xy = initial_devices(s, seed)
    policies = make_policies(s, seed)
    grid, cell_km2 = coverage_grid(s["area.width_m"], s["area.height_m"], s["metrics.area_cell_m"])
    sample_every = max(1, round(s["metrics.sample_period_s"] / s["uavs.decision_period_s"]))
    samples = []
    decisions, t0 = 0, time.perf_counter()
    episodes = s["learning.episodes"] + s["learning.eval_episodes"]
    for ep in range(episodes):
        rng = stream(seed, "plain", ep)
        for p in policies:
            p.begin_episode(ep, ep < s["learning.episodes"])
        xyz = start_positions(s)
        mob = mobile_xy.copy()
        vel = np.zeros_like(mob)
        battery = np.full(n, s["uavs.battery_j"])
        alive = np.ones(n, dtype=bool)
        prev_e = np.zeros(n)
        devices = np.concatenate([static_xy, mob])
        scores = connection_scores(associate(devices, xyz, radio), n)
        obs = [_obs(j, 0, xyz, alive, scores) for j in range(n)]
        prev_total = [o.local_total for o in obs]
        for step in range(s["learning.max_steps"]):
            if not alive.any():
                break
            actions = [policies[j].act(obs[j]) if alive[j] else 6 for j in range(n)]
            energy = np.zeros(n)
            for j in np.flatnonzero(alive):
                unit = ACTION_UNIT[actions[j]]
                target = np.clip(
                    xyz[j] + unit * (s["uavs.vertical_step_m"] if unit[2] else s["uavs.step_m"]), lower, upper
                )
                t_fly = math.dist(target, xyz[j]) / s["uavs.speed_mps"]
                energy[j] = p_move * t_fly + p_hover * (s["uavs.decision_period_s"] - t_fly)
                xyz[j] = target
            battery -= energy
            alive &= battery > 0
            # Random walk: a new heading every leg_s steps, reflected at the border.
            if step % int(s["devices.leg_s"]) == 0:
                speed = rng.uniform(s["devices.speed_min_mps"], s["devices.speed_max_mps"], len(mob))
                theta = rng.uniform(0, 2 * np.pi, len(mob))
                vel = np.column_stack([speed * np.cos(theta), speed * np.sin(theta)])
            mob = mob + vel
            out = (mob < 0) | (mob > size)
            vel[out] = -vel[out]
            mob = np.clip(mob, 0, size)
            devices = np.concatenate([static_xy, mob])
            serving = associate(devices, xyz[alive], radio)
            scores = connection_scores(serving, n)
            if step % sample_every == 0:  # the monitor's network sample
                area = area_covered_km2(grid, cell_km2, xyz[alive], radio)
                samples.append((connected_fraction(serving), jain_fairness(scores), area))
            full = np.zeros(n, dtype=np.int64)
            full[np.flatnonzero(alive)] = scores[: alive.sum()]
            for j in np.flatnonzero(alive):
                nxt = _obs(j, step + 1, xyz, alive, full)
                r = dqlsi_reward(
                    full[j], obs[j].score, nxt.local_total, prev_total[j], energy[j], prev_e[j] or energy[j]
                )
                policies[j].learn(obs[j], actions[j], r, nxt)
                obs[j], prev_total[j] = nxt, nxt.local_total
                decisions += 1
            prev_e = energy
    return decisions, time.perf_counter() - t0


def _obs(j, step, xyz, alive, scores) -> Observation:
    d = np.sqrt(((xyz - xyz[j]) ** 2).sum(axis=1))
    d[~alive] = np.nan
    others = np.arange(len(xyz)) != j
    held = np.where(alive, scores, np.nan)[others].astype(float)
    return Observation(
        j,
        float(step),
        step,
        xyz[j].copy(),
        d[others],
        int(scores[j]),
        held,
        np.zeros(len(held)),
        0.0,
        0.0,
        float(scores[j] + np.nansum(held)),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios/paper/dynamic_even_rw.toml"))
    ap.add_argument("--episodes", type=int, default=3, help="learning episodes (plus 1 evaluation episode)")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many timings")
    args = ap.parse_args()
    scenario = load_scenario(args.scenario, [f"learning.episodes={args.episodes}", "learning.eval_episodes=1"])
    print(f"scenario {args.scenario}: {args.episodes} learning + 1 evaluation episodes, best of {args.repeat}")
    best = {}
    for name, fn in (("des", des), ("plain", plain_loop)):
        rates = []
        for _ in range(args.repeat):
            gc.collect()
            n, dt = fn(scenario)
            rates.append(n / dt)
        best[name] = max(rates)
        runs = ", ".join(f"{r:.0f}" for r in rates)
        print(f"{name:>6}: {best[name]:9.0f} agent decisions/s  ({n} decisions, runs: {runs})")
    print(f" ratio: DES reaches {best['des'] / best['plain']:.2f} x the plain loop's rate")
    tracemalloc.start()
    des(scenario)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(
        f"memory: peak traced by Python during one DES run {peak / 2**20:.1f} MiB; "
        f"process max RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB"
    )


if __name__ == "__main__":
    main()
