"""Trivial baselines (uavbs_des.trivial, uavbs_des.models.trivial, benchmarks/bench_trivial.py): the
policies do what they say through the env, the env and the run API give the same numbers, and the
best baseline and the paired differences are the ones computed by hand."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import needs

from uavbs_des.models.config import load_scenario
from uavbs_des.models.policy import ACTIONS, STATIONARY
from uavbs_des.models.statistics import t_interval
from uavbs_des.models.trivial import CONSTANTS, TRIVIAL, moves_allowed, trivial_policies
from uavbs_des.trivial import (
    Outcome,
    best_baseline,
    best_constant,
    evaluate,
    named,
    outcomes_csv,
    paired,
    read_outcomes,
)

ROOT = Path(__file__).resolve().parents[2]
FORWARD = ACTIONS.index("forward")


@pytest.mark.parametrize("name", ["forward", "random", "constant_left"])
@pytest.mark.parametrize("scenario", ["paper/static", "paper/dynamic_even_rw"])
def test_the_env_and_the_run_api_give_the_same_outcome(scenario, name):
    needs("pettingzoo")
    via_env = evaluate(scenario, name, 3, episodes=2, first_episode=4)
    via_run = evaluate(scenario, name, 3, episodes=2, first_episode=4, through="run")
    assert via_env == via_run
    assert via_env.placed == 2 and 0.0 < via_env.placement_connected_fraction < 1.0


def test_the_policies_act_as_named_and_random_keeps_to_the_envs_mask():
    needs("pettingzoo")
    from uavbs_des.env import parallel_env

    env = parallel_env("paper/static")
    p = env.scenario.params
    for name, expect in (("forward", FORWARD), ("hover", STATIONARY), ("constant_up", 0)):
        pols = trivial_policies(name, p, 0, 4)
        _, infos = env.reset(seed=0)
        assert all(pols[j].act(infos[a]["observation"]) == expect for j, a in enumerate(env.agents))
    pols = trivial_policies("random", p, 0, 4)
    for q in pols:
        q.begin_episode(0, False)
    _, infos = env.reset(seed=0)
    drawn = set()
    while env.agents:
        actions = {}
        for a in env.agents:
            obs = infos[a]["observation"]
            mask = infos[a]["action_mask"]
            mine = moves_allowed(obs.position_m, pols[0].lower_m, pols[0].upper_m, pols[0].moves_m)
            assert mine.tolist() == mask.astype(bool).tolist()  # the same mask as the env's
            actions[a] = pols[int(a[4:])].act(obs)
            assert mask[actions[a]] == 1
        drawn |= set(actions.values())
        _, _, _, _, infos = env.step(actions)
    assert len(drawn) >= 4  # it draws among several actions, not one
    with pytest.raises(ValueError, match="unknown trivial policy 'sideways'"):
        trivial_policies("sideways", p, 0, 4)


def test_random_draws_depend_on_seed_agent_and_episode_only():
    p = load_scenario(ROOT / "scenarios" / "paper" / "static.toml").params
    a, b = trivial_policies("random", p, 5, 2), trivial_policies("random", p, 5, 2)
    a[0].begin_episode(3, False)
    b[0].begin_episode(3, False)
    assert [a[0].rng.integers(7) for _ in range(20)] == [b[0].rng.integers(7) for _ in range(20)]
    a[1].begin_episode(3, False)
    b[0].begin_episode(3, False)
    assert [a[1].rng.integers(7) for _ in range(20)] != [b[0].rng.integers(7) for _ in range(20)]


def out(policy: str, seed: int, cf: float, scenario: str = "s") -> Outcome:
    return Outcome(scenario, policy, seed, 5, 5, cf, 10.0, 30.0)


def test_best_constant_best_baseline_named_and_paired_differences():
    needs("scipy")
    rows = [out(n, s, 0.2) for n in CONSTANTS for s in (0, 1)]
    rows = [o for o in rows if o.policy not in ("constant_left", "constant_stationary")]
    rows += [out("constant_left", 0, 0.6), out("constant_left", 1, 0.7)]
    rows += [out("constant_stationary", 0, 0.3), out("constant_stationary", 1, math.nan)]  # seed 1 never placed
    rows += [out("random", 0, 0.5), out("random", 1, 0.5)]
    assert best_constant(rows, "s") == "constant_left"
    assert best_baseline(rows, "s") == ("constant_left", {0: 0.6, 1: 0.7})
    names = {(o.policy, o.seed): o.placement_connected_fraction for o in named(rows)}
    assert names[("best_constant", 1)] == 0.7 and names[("forward", 0)] == 0.2 and names[("hover", 0)] == 0.3
    assert {p for p, _ in names} == {"forward", "hover", "random", "best_constant"}
    # random beats every constant: it is the best baseline
    better = [o for o in rows if o.policy != "random"] + [out("random", 0, 0.9), out("random", 1, 0.8)]
    assert best_baseline(better, "s")[0] == "random"
    d = paired({0: 0.75, 1: 0.65, 2: 0.9}, {0: 0.6, 1: 0.7})  # seed 2 has no baseline
    assert d == pytest.approx({0: 15.0, 1: -5.0})
    mean, half, n = t_interval(d.values())
    assert (mean, n) == (pytest.approx(5.0), 2) and half == pytest.approx(12.706 * 14.142 / 2**0.5, rel=1e-3)


def test_bench_trivial_tables_read_methods_against_the_best_baseline(tmp_path, capsys):
    needs("scipy")
    spec = importlib.util.spec_from_file_location("bench_trivial", ROOT / "benchmarks" / "bench_trivial.py")
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench
    spec.loader.exec_module(bench)
    rows = [out(n, s, 0.2 + 0.1 * (n == "constant_forward") + 0.01 * s) for n in (*CONSTANTS, "random") for s in (0, 1)]
    csv_path = tmp_path / "t.csv"
    csv_path.write_text(outcomes_csv(rows))
    assert read_outcomes(csv_path) == rows  # exact floats
    curves = [{"scenario": "s", "method": "ippo", "seed": str(s), "kind": "eval",
               "placement_connected_fraction": str(v)} for s, v in ((0, 0.35), (1, 0.25))]  # fmt: skip
    table = bench.tables(rows, curves)
    assert "| s | best constant (forward) | 2 | 0.305 +- 0.064 |" in table  # 0.30, 0.31: 12.706 x 0.00707 / sqrt 2
    assert "| s | ippo (against constant_forward) | 2 | -0.5 +- 69.9 | 1 |" in table  # +5, -6: 12.706 x 7.778 / sqrt 2
    assert bench.main(["--read", str(csv_path), "--episodes", "0"]) == 2
    assert capsys.readouterr().err.strip() == "error: --episodes must be at least 1, got 0"


def test_trivial_names_cover_the_seven_constants():
    assert set(TRIVIAL) == {"forward", "hover", "random", *CONSTANTS} and len(CONSTANTS) == len(ACTIONS)
    assert np.array_equal(sorted(CONSTANTS.values()), np.arange(len(ACTIONS)))


def test_the_reproductions_section_reads_each_method_against_the_best_baseline_by_run():
    needs("scipy")
    from uavbs_des.experiments import reproduce_trivial as RTV
    from uavbs_des.experiments.reproduce_tasks import Plan

    plan = Plan(runs=2, methods=("dqlsi", "es"), settings=("static",))
    trivial = [
        {"policy": p, "setting": "static", "run": r, "placement_connected_fraction": v}
        for p in RTV.POLICIES
        for r, v in enumerate({"constant_forward": (0.70, 0.72), "random": (0.45, 0.44)}.get(p, (0.4, "")))
    ]  # a constant with one run never placed ("") keeps only its other run
    rows = [
        {"method": m, "setting": "static", "run": r, "placement_connected_fraction": v}
        for m, vals in (("dqlsi", (0.80, 0.70)), ("es", (0.95, 0.97)))
        for r, v in enumerate(vals)
    ]
    assert RTV.best_policy(trivial, "static") == "constant_forward"
    text = RTV.trivial_markdown(rows, trivial, plan)
    # forward 70, 72: 71.0 +- 12.706 x 1.414 / sqrt 2 = 12.7; hover 40 (one run)
    assert "| static | 71.0 ± 12.7 | 40.0 | 44.5 ± 6.4 | forward: 71.0 ± 12.7 | forward |" in text
    # DQLSI - forward: +10, -2 points: +4.0 +- 76.2, one run below; ES: +25, +25
    assert "| DQLSI | +4.0 ± 76.2 (1 below) |" in text and "| ES | +25.0 ± 0.0 |" in text
    assert RTV.trivial_markdown(rows, [], plan) == ""
