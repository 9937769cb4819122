"""Trivial baselines: policies that learn nothing, driven through the PettingZoo environment.

A learned method is worth what it places above these, on the same seeds (issue 41). The
policies (:mod:`uavbs_des.models.trivial`, by name :data:`POLICIES`):

* ``forward``: every UAV flies forward (+y, north) at every decision;
* ``hover``: every UAV stays where it started (stationary at every decision);
* ``random``: every UAV draws uniformly among the actions its mask allows (the env's
  ``infos[agent]["action_mask"]``), from a stream of its own per (seed, UAV, episode);
* ``constant_<action>``: every UAV takes that action at every decision (``constant_forward`` is
  ``forward``, ``constant_stationary`` is ``hover``). The *best constant* of a scenario
  (:func:`best_constant`) is the one with the highest mean over the seeds evaluated -- chosen on
  those same seeds, so it is a little optimistic for a constant (the best of seven).

:func:`evaluate` drives ``uavbs_des.env.parallel_env(scenario)`` as it is (the goal terminates,
as in ``uavbs-des run``) for ``episodes`` episodes of a seed, episodes ``first_episode`` ... (0 ...:
``reset(seed=seed)`` and on; the seed's devices, as the MARL benchmark's fixed layout);
``through="run"`` runs the same policies on the run API (``uavbs_des.run.run_episode``) instead,
which needs no PettingZoo and gives the same numbers (tests/front/test_trivial.py). The outcome of
an episode is what ``uavbs-des run`` writes (``uavbs_des.run.episode_rows``): the connected
fraction at placement (every UAV flying holds at its goal) and the energy to it; a seed's value
is the mean over its episodes that placed. :func:`paired` gives a method's differences from a
baseline seed by seed, :func:`~uavbs_des.models.statistics.t_interval` their mean and 95 % Student-t interval.

    from uavbs_des.trivial import evaluate_all, named
    rows = named(evaluate_all(["paper/static"], range(20)))
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavbs_des.models.config import Scenario, load_scenario
from uavbs_des.models.trivial import CONSTANTS, TRIVIAL, trivial_policies

#: The trivial policies by name (:data:`uavbs_des.models.trivial.TRIVIAL`).
POLICIES = TRIVIAL


@dataclass(frozen=True)
class Outcome:
    """One trivial policy on one seed: the mean over its episodes that placed.

    Attributes:
        scenario: The scenario's name or path, as given.
        policy: The policy's name (:data:`POLICIES`).
        seed: The run's seed.
        episodes: Episodes run.
        placed: Of those, the ones that ended at placement.
        placement_connected_fraction: Connected fraction at placement (0..1), NaN if none placed.
        placement_energy_kj: Energy to placement, all UAVs (kJ), NaN if none placed.
        steps: Environment steps per episode (mean).
    """

    scenario: str
    policy: str
    seed: int
    episodes: int
    placed: int
    placement_connected_fraction: float
    placement_energy_kj: float
    steps: float

    def row(self) -> dict[str, Any]:
        return asdict(self)


#: The columns of a CSV of outcomes (:func:`outcomes_csv`), the fields of :class:`Outcome`.
COLUMNS = ("scenario", "policy", "seed", "episodes", "placed", "placement_connected_fraction",
           "placement_energy_kj", "steps")  # fmt: skip


def outcomes_csv(outcomes: Iterable[Outcome]) -> str:
    """The outcomes as CSV text, floats exact (``repr``), so that :func:`read_outcomes` gives them back."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for o in outcomes:
        w.writerow([repr(v) if isinstance(v, float) else v for v in (getattr(o, k) for k in COLUMNS)])
    return buf.getvalue()


def read_outcomes(path: str | Path) -> list[Outcome]:
    """The outcomes of a CSV written from :func:`outcomes_csv`."""
    with open(path, newline="") as f:
        return [
            Outcome(r["scenario"], r["policy"], int(r["seed"]), int(r["episodes"]), int(r["placed"]),
                    float(r["placement_connected_fraction"]), float(r["placement_energy_kj"]), float(r["steps"]))
            for r in csv.DictReader(f)
        ]  # fmt: skip


def evaluate(
    scenario: str | Scenario,
    name: str,
    seed: int,
    episodes: int = 5,
    overrides: Mapping[str, Any] | None = None,
    first_episode: int = 0,
    through: str = "env",
) -> Outcome:
    """The trivial policy ``name`` on ``scenario`` (with ``overrides``) for ``episodes`` episodes
    of ``seed`` from ``first_episode``: through the env (``through="env"``) or the run API
    (``"run"``); the mean outcome of the episodes that placed."""
    from uavbs_des.run import episode_rows, run_episode

    scen = _scenario(scenario, overrides)
    policies = trivial_policies(name, scen.params, seed, scen.params.n_slots)
    if through == "env":
        from uavbs_des.env import parallel_env

        env = parallel_env(scen)
    elif through != "run":
        raise ValueError(f"through must be 'env' or 'run', got {through!r}")
    cf, kj, steps = [], [], []
    for ep in range(first_episode, first_episode + episodes):
        if through == "run":
            world = run_episode(scen, seed, ep, policies, False)
            n = max(u.record.steps for u in world.uavs)
        else:
            for p in policies:
                p.begin_episode(ep, False)
            _, infos = env.reset(seed=seed, options={"episode": ep})
            n = 0
            while env.agents:
                actions = {a: policies[env.possible_agents.index(a)].act(infos[a]["observation"]) for a in env.agents}
                _, _, _, _, infos = env.step(actions)
                n += 1
            world = env.world
        _, row = episode_rows(world, "eval")
        steps.append(n)
        if not math.isnan(float(row["placement_connected_fraction"])):
            cf.append(float(row["placement_connected_fraction"]))
            kj.append(float(row["placement_energy_kj"]))
    return Outcome(
        scenario=str(scenario if isinstance(scenario, str) else scen.source),
        policy=name,
        seed=int(seed),
        episodes=episodes,
        placed=len(cf),
        placement_connected_fraction=float(np.mean(cf)) if cf else math.nan,
        placement_energy_kj=float(np.mean(kj)) if kj else math.nan,
        steps=float(np.mean(steps)),
    )


def _scenario(scenario: str | Scenario, overrides: Mapping[str, Any] | None) -> Scenario:
    if not isinstance(scenario, Scenario):
        from uavbs_des.io import shipped

        scenario = load_scenario(shipped.resolve(scenario))
    return scenario.with_overrides(dict(overrides), "overrides") if overrides else scenario


def evaluate_all(
    scenarios: Iterable[str],
    seeds: Iterable[int],
    episodes: int = 5,
    overrides: Mapping[str, Any] | None = None,
    names: Sequence[str] = ("random", *CONSTANTS),
    first_episode: int = 0,
    through: str = "env",
) -> list[Outcome]:
    """Every policy of ``names`` on every scenario and seed (:func:`evaluate`); ``forward`` and
    ``hover`` are the constants ``constant_forward`` and ``constant_stationary`` (:func:`named`
    gives them their names)."""
    seeds = list(seeds)
    return [
        evaluate(s, n, seed, episodes, overrides, first_episode, through)
        for s in scenarios
        for n in names
        for seed in seeds
    ]


def values(outcomes: Iterable[Outcome], scenario: str, name: str) -> dict[int, float]:
    """Connected fraction at placement per seed of one policy on one scenario."""
    return {o.seed: o.placement_connected_fraction for o in outcomes if o.scenario == scenario and o.policy == name}


def best_constant(outcomes: Sequence[Outcome], scenario: str) -> str:
    """The constant policy with the highest mean connected fraction at placement over the seeds
    of ``scenario`` (seeds that never placed left out of its mean); the first in action order on a tie."""
    means = {n: np.nanmean(list(values(outcomes, scenario, n).values()) or [math.nan]) for n in CONSTANTS}
    means = {n: m for n, m in means.items() if not math.isnan(m)}
    if not means:
        raise ValueError(f"no constant policy placed on {scenario}")
    return max(means, key=lambda n: (means[n], -CONSTANTS[n]))


def named(outcomes: Sequence[Outcome]) -> list[Outcome]:
    """The outcomes under the baselines' names: ``forward``, ``hover``, ``random`` and
    ``best_constant`` (the best constant of each scenario; its action is :func:`best_constant`'s)."""
    out = []
    for scen in dict.fromkeys(o.scenario for o in outcomes):
        best = best_constant(outcomes, scen)
        alias = {"constant_forward": ["forward"], "constant_stationary": ["hover"], "random": ["random"]}
        alias.setdefault(best, []).append("best_constant")
        for o in outcomes:
            if o.scenario == scen:
                out += [Outcome(**(o.row() | {"policy": a})) for a in alias.get(o.policy, [])]
    return out


def best_baseline(outcomes: Sequence[Outcome], scenario: str) -> tuple[str, dict[int, float]]:
    """The best trivial baseline of ``scenario``, the one every learned method is read against:
    the best constant (:func:`best_constant`) or ``random``, whichever has the higher mean (the
    constant on a tie); its policy's name and its connected fraction at placement per seed."""
    const = best_constant(outcomes, scenario)
    cands = {n: values(outcomes, scenario, n) for n in (const, "random")}
    means = {n: float(np.nanmean(list(v.values()))) if v else -math.inf for n, v in cands.items()}
    top = const if means[const] >= means["random"] else "random"
    return top, cands[top]


def paired(method: Mapping[int, float], baseline: Mapping[int, float]) -> dict[int, float]:
    """``method`` minus ``baseline`` on the seeds both have (finite), in points (x 100)."""
    return {
        s: 100.0 * (method[s] - baseline[s])
        for s in sorted(method)
        if s in baseline and math.isfinite(method[s]) and math.isfinite(baseline[s])
    }
