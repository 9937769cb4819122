"""A new mobility model in one file: Gauss-Markov devices (docs/EXTENDING.md, "A new mobility model").

The Gauss-Markov model (Liang & Haas 1999; Camp, Boleng & Davies 2002, Sec. 2.6) gives each
device a speed and a direction that change every ``gm_step_s`` seconds with memory ``alpha``:

    s_n = alpha s_{n-1} + (1 - alpha) s_mean + sqrt(1 - alpha^2) sigma_s z_n
    d_n = alpha d_{n-1} + (1 - alpha) d_mean + sqrt(1 - alpha^2) sigma_d z'_n

with z_n, z'_n standard normal draws from the device's own stream. alpha = 0 is memoryless
(a new velocity every step, like a random walk), alpha = 1 straight lines. Each device keeps
its first direction (uniform in [0, 2 pi)) as its mean direction d_mean and starts at
s_mean; a negative speed moves it backwards. Instead of Camp et al.'s steering away from the
edges, the model is *reflecting*: it moves the devices on the unbounded plane (it keeps their
unfolded positions and starts each leg there) and the simulator folds the legs into the area
in closed form, as it does for the random walk; so a device's velocity remembers its
direction across a reflection.

Registering it (importing this file) adds ``devices.mobility = "gauss_markov"`` and its five
keys ``devices.gm_*``, checked like every scenario key; they appear in a scenario (and in its
``summary.json``) only when it uses the model. Every device's legs last ``gm_step_s``, so the
model is *grouped*: one SimPy process moves every batch of devices added together.

Run as a script, it compares the model with the random walk on a paper scenario:

    python scenarios/examples/gauss_markov.py [--scenario scenarios/paper/dynamic_even_rw.toml]
        [--seed 0] [--episodes N] [--eval-episodes N] [--set KEY=VALUE ...]

It prints one line per mobility model: the connected fraction, fairness and energy per agent
(kJ), means over the evaluation episodes. Bad input ends with one ``error:`` line and exit
status 2.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from uavbs_des.models.checks import Param, number
from uavbs_des.models.config import ScenarioError
from uavbs_des.models.mobility import MobilityModel, register_mobility

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SCENARIO = ROOT / "scenarios" / "paper" / "dynamic_even_rw.toml"


@register_mobility("gauss_markov")
class GaussMarkov(MobilityModel):
    """Gauss-Markov speed and direction, reflected at the border (see the module docstring)."""

    params = {
        "gm_alpha": Param(number(0, 1), 0.75, "", "Gauss-Markov memory: 0 memoryless, 1 straight lines."),
        "gm_step_s": Param(number(0, lo_open=True), 5.0, "s", "Gauss-Markov: time between two updates."),
        "gm_mean_speed_mps": Param(number(0), 3.0, "m/s", "Gauss-Markov: mean speed."),
        "gm_speed_sd_mps": Param(number(0), 1.0, "m/s", "Gauss-Markov: standard deviation of the speed."),
        "gm_direction_sd_rad": Param(number(0), 0.5, "rad", "Gauss-Markov: standard deviation of the direction."),
    }
    grouped = True  # every leg lasts gm_step_s: one process for a batch of devices
    reflecting = True  # the simulator folds the legs into the area

    def group_legs(self, rngs, where):
        alpha = self.gm_alpha
        noise = math.sqrt(1.0 - alpha * alpha)
        speed = np.full(len(rngs), self.gm_mean_speed_mps)
        mean_direction = np.array([2.0 * math.pi * rng.random() for rng in rngs])
        direction = mean_direction.copy()
        pos = np.array(where(), dtype=float)  # inside the area at first; unfolded from then on
        while True:
            vel = np.column_stack([speed * np.cos(direction), speed * np.sin(direction)])
            yield pos, vel, self.gm_step_s
            pos = pos + vel * self.gm_step_s
            z = np.array([rng.standard_normal(2) for rng in rngs])  # (K, 2), each from its own stream
            speed = alpha * speed + (1.0 - alpha) * self.gm_mean_speed_mps + noise * self.gm_speed_sd_mps * z[:, 0]
            direction = alpha * direction + (1.0 - alpha) * mean_direction + noise * self.gm_direction_sd_rad * z[:, 1]


def _parser() -> argparse.ArgumentParser:
    from uavbs_des.cli import add_scenario_options  # the front: only the script needs it

    p = argparse.ArgumentParser(description="Gauss-Markov devices against the random walk.")
    add_scenario_options(p, str(DEFAULT_SCENARIO), "scenario file (with mobile devices)")
    p.add_argument("--seed", type=int, default=0)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    from uavbs_des.cli import scenario_from_options
    from uavbs_des.run import run  # the front: only the script needs it, not the model

    args = _parser().parse_args(argv)
    try:
        base = scenario_from_options(args)
        if base["devices.mobile"] == 0:
            raise ScenarioError(args.scenario, "devices.mobile", "must be > 0 to compare mobility models")
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.seed < 0:
        print("error: --seed: must be >= 0", file=sys.stderr)
        return 2
    print(f"{'mobility':<13} {'connected':>9} {'fairness':>8} {'kJ/agent':>8}")
    for model in ("random_walk", "gauss_markov"):
        summary = run(base.with_overrides({"devices.mobility": model}), seed=args.seed).summary()
        print(
            f"{model:<13} {summary['connected_fraction']:>9.3f} {summary['fairness']:>8.3f} "
            f"{summary['energy_kj_per_agent']:>8.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
