"""A new reward in one file: Eq. 8 that also penalises altitude (docs/EXTENDING.md, "A new reward").

DQLSI's reward (paper Eq. 8, :class:`uavbs_des.models.reward.DQLSIReward`) is indifferent to
altitude, so an agent that serves as many devices at 400 m as at 200 m has no reason to come
down -- though a lower UAV-BS is less exposed, and a UAV higher than it needs to be covers
more of the ground its neighbours cover. This reward adds to Eq. 8 a penalty that grows with
the UAV's altitude after the step:

    R = R_Eq.8 - WEIGHT (h - h_min) / (h_max - h_min)

with h_min, h_max the scenario's altitude band (``uavs.altitude_min_m``, ``uavs.altitude_max_m``),
so the penalty lies in [-WEIGHT, 0]. WEIGHT = 0.5 is half of one of Eq. 8's three terms: a
UAV still climbs if that wins it devices, but not otherwise. (A variant with another weight is
a subclass that sets ``WEIGHT`` and registers under its own name.)

Registering it (importing this file) lets a scenario choose it with
``learning.reward = "altitude_penalty"``. Run as a script, it trains DQLSI with each reward on a
paper scenario and compares them:

    python scenarios/examples/altitude_reward.py [--scenario scenarios/paper/static.toml]
        [--seed 0] [--episodes N] [--eval-episodes N] [--set KEY=VALUE ...]

It prints one line per reward: the connected fraction and energy per agent (kJ), means over
the evaluation episodes, and the mean altitude (m) of the UAVs at the end of one more greedy
episode. Bad input ends with one ``error:`` line and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from uavbs_des.models.config import ScenarioError
from uavbs_des.models.policy import Observation
from uavbs_des.models.reward import DQLSIReward, register_reward

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SCENARIO = ROOT / "scenarios" / "paper" / "static.toml"


@register_reward("altitude_penalty")
class AltitudePenaltyReward(DQLSIReward):
    """Eq. 8 minus ``WEIGHT`` times the UAV's height within the altitude band (0 at the bottom,
    1 at the top) after the step."""

    WEIGHT = 0.5

    def __init__(self, scenario: Mapping[str, Any]) -> None:
        super().__init__(scenario)
        self.h_min_m = scenario["uavs.altitude_min_m"]
        band = scenario["uavs.altitude_max_m"] - self.h_min_m
        self.band_m = band if band > 0.0 else 1.0  # a flat band: every UAV at h_min, no penalty

    def __call__(self, prev: Observation, now: Observation, energy_j: float, prev_energy_j: float) -> float:
        height = (float(now.position_m[2]) - self.h_min_m) / self.band_m
        return super().__call__(prev, now, energy_j, prev_energy_j) - self.WEIGHT * height


def _parser() -> argparse.ArgumentParser:
    from uavbs_des.cli import add_scenario_options  # the front: only the script needs it

    p = argparse.ArgumentParser(description="DQLSI with Eq. 8 against Eq. 8 with an altitude penalty.")
    add_scenario_options(p, str(DEFAULT_SCENARIO), "scenario file")
    p.add_argument("--seed", type=int, default=0)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    from uavbs_des.cli import scenario_from_options
    from uavbs_des.run import run, run_episode  # the front: only the script needs it

    args = _parser().parse_args(argv)
    try:
        base = scenario_from_options(args)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.seed < 0:
        print("error: --seed: must be >= 0", file=sys.stderr)
        return 2
    print(f"{'reward':<17} {'connected':>9} {'kJ/agent':>8} {'altitude_m':>10}")
    for reward in ("dqlsi", "altitude_penalty"):
        s = base.with_overrides({"learning.reward": reward})
        result = run(s, seed=args.seed)
        summary = result.summary()
        # One more greedy episode with the trained policies, to see where the UAVs end up.
        world = run_episode(s, args.seed, s["learning.episodes"], result.policies, learning=False)
        altitude = float(world.uav_xyz_now()[: s["uavs.count"], 2].mean())
        connected, kj = summary["connected_fraction"], summary["energy_kj_per_agent"]
        print(f"{reward:<17} {connected:>9.3f} {kj:>8.2f} {altitude:>10.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
