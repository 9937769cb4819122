"""Cooperative MARL methods (BenchMARL on TorchRL: MAPPO, IPPO, QMIX) against DQLSI on the same
world: learning curves of the connected fraction at placement and of the energy to placement,
against agent decisions and against CPU time.

    pip install -e '.[marl]'          # torch 2.13 CPU, BenchMARL, TorchRL (docs/ENV.md)
    python benchmarks/bench_marl.py [--methods mappo ippo] [--scenarios paper/static paper/dynamic_even_rw]
                                    [--seeds 0 1 2 3 4] [--budget AGENT_STEPS] [--reward eq8]
                                    [--dqlsi-episodes 100] [--out runs/bench_marl] [--quick]

Each (method, scenario, seed) trains one BenchMARL experiment on ``uavbs_des.env.parallel_env``
as it is (fixed-agent mode), through TorchRL's ``PettingZooWrapper``:
the action masks of the env (``infos[agent]["action_mask"]``) mask the policy, and MAPPO's and
QMIX's centralised parts get the env's global ``state()``. The only layer in between,
:class:`Adapter`, scales the observations and the state to [0, 1] by their spaces' bounds and
keeps of the infos only the action mask and ``flying`` (TorchRL makes a tensor of every info at
every step), adding the episode's outcome as
``uavbs-des run`` computes it (``uavbs_des.run.episode_rows``) in the step that ends it.

DQLSI runs as ``uavbs-des run SCENARIO --seed S --episodes E`` (a subprocess; its overall.csv
and episodes.csv give its per-episode curve, :func:`decisions_of` its decisions; its CPU time,
the child's, start-up included, is spread over the episodes in proportion to the periods they
simulated).

``--layout fixed`` (the default) is the task DQLSI's numbers are for: every episode of a run
has the devices of its seed (``uavbs-des run --seed S``), and every env copy of a MARL run and
its greedy evaluation run on that layout. ``--layout fresh`` draws new devices in every episode
(``devices.fresh_layout_each_episode``) for every method, DQLSI included: MARL's env copies and
its evaluation then run their own seeds' layouts, so the evaluation is on unseen layouts.

Writes OUT/curves.csv (one row per training batch of a MARL method, one per episode of DQLSI,
plus the greedy evaluation rows), OUT/trivial.csv (the trivial baselines of uavbs_des.trivial on
every scenario and seed evaluated: every UAV forward, hovering, random masked, every constant),
OUT/summary.md (the table, every method also read against the best trivial baseline),
OUT/bench_marl.png (the curves, the baselines as horizontal lines) and OUT/bench_marl_paired.png
(each method and the best trivial baseline minus DQLSI, seed by seed), all atomically. A MARL run with a
``--reward`` other than Eq. 8 is named for it there (``ippo+level``), beside the Eq. 8 runs. ``--budget`` is in
agent steps (env steps x UAV slots); the decisions axis counts only the steps of UAVs flying
and deciding. Seeding: the same seed gives the same curve (torch, numpy and every env copy are
seeded from it; one torch thread).
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import io
import itertools
import math
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavbs_des.io import shipped
from uavbs_des.io.atomic import write_atomic
from uavbs_des.models.config import load_scenario
from uavbs_des.models.statistics import t_interval

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("paper/static", "paper/dynamic_even_rw")
METHODS = ("mappo", "ippo", "qmix")
#: The columns of curves.csv.
COLUMNS = (
    "scenario",
    "method",
    "seed",
    "layout",
    "kind",
    "point",
    "agent_steps",
    "decisions",
    "cpu_s",
    "episodes",
    "placed",
    "placement_connected_fraction",
    "placement_energy_kj",
)
#: The env's infos that reach TorchRL besides the action mask (each key costs a tensor a step), and the
#: episode's outcome.
INFO_KEYS = ("flying",)
OUTCOME_KEYS = ("episode_end", "placement_connected_fraction", "placement_energy_kj")


def require(*modules: str) -> None:
    """Exit with one line and status 2, before any run, if a module of the extra is missing."""
    for name in modules:
        if importlib.util.find_spec(name) is None:
            print(f"error: {name} is missing: pip install -e '.[marl]' (docs/ENV.md)", file=sys.stderr)
            sys.exit(2)


# --- the env for TorchRL ------------------------------------------------------------------------


def make_adapter(scenario: str, overrides: dict[str, Any], fresh: bool = True):
    """The env of ``scenario`` in fixed-agent mode, with fresh layouts (or the seed's in every
    episode), wrapped in :class:`Adapter`."""
    from gymnasium import spaces
    from pettingzoo.utils.wrappers import BaseParallelWrapper

    from uavbs_des.env import parallel_env
    from uavbs_des.run import episode_rows

    class Adapter(BaseParallelWrapper):
        """Observations and state scaled to [0, 1] by their Box bounds (as SuperSuit's
        ``normalize_obs_v0``); of the infos the action mask and ``flying`` only, plus the
        episode's outcome in the step that ends it (NaN before): ``placement_connected_fraction``
        and ``placement_energy_kj`` of overall.csv, and ``episode_end`` = 1."""

        def __init__(self, env) -> None:
            super().__init__(env)
            box = {a: env.observation_space(a) for a in env.possible_agents}
            self._lo = {a: b.low.astype(np.float64) for a, b in box.items()}
            self._span = {a: np.where(b.high > b.low, b.high - b.low, 1.0) for a, b in box.items()}
            self._spaces = {a: spaces.Box(0.0, 1.0, b.shape, np.float32) for a, b in box.items()}
            s = env.state_space
            self._slo, self._sspan = s.low.astype(np.float64), np.where(s.high > s.low, s.high - s.low, 1.0)
            self.state_space = spaces.Box(0.0, 1.0, s.shape, np.float32)

        def observation_space(self, agent):
            return self._spaces[agent]

        def _obs(self, obs):
            return {a: ((o - self._lo[a]) / self._span[a]).astype(np.float32) for a, o in obs.items()}

        def _infos(self, infos, end: bool):
            outcome = {k: math.nan for k in OUTCOME_KEYS[1:]}
            if end:
                _, row = episode_rows(self.env.unwrapped.world, "learn")
                outcome = {k: float(row[k]) for k in OUTCOME_KEYS[1:]}
            return {
                a: {"action_mask": np.asarray(i["action_mask"], dtype=bool)}
                | {k: np.float32(i[k]) for k in INFO_KEYS}
                | {"episode_end": np.float32(end)}
                | {k: np.float32(v) for k, v in outcome.items()}
                for a, i in infos.items()
            }

        def reset(self, seed=None, options=None):
            obs, infos = self.env.reset(seed=seed, options=options)
            return self._obs(obs), self._infos(infos, False)

        def step(self, actions):
            obs, rewards, terms, truncs, infos = self.env.step(actions)
            return self._obs(obs), rewards, terms, truncs, self._infos(infos, not self.env.agents)

        def state(self):
            return ((self.env.state() - self._slo) / self._sspan).astype(np.float32)

    env = parallel_env(scenario, {"devices.fresh_layout_each_episode": fresh, **overrides}, keep_agents=True)
    return Adapter(env)


def marl_classes() -> tuple[type, type]:
    """BenchMARL's extension classes for the env: the task (``TaskClass``) and the callback that
    records the curve. Defined once on first use (they need the extra) and put in this module's
    namespace, because BenchMARL pickles the task and the callbacks into its run folder."""
    if "UAVBSTask" in globals():
        return globals()["UAVBSTask"], globals()["CurveCallback"]
    from benchmarl.environments.common import TaskClass
    from benchmarl.experiment import Callback
    from torchrl.data import Composite
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    def only(spec, group_map, keep: str):
        spec = spec.clone()
        for group in group_map:
            for k in list(spec[group].keys()):
                if k != keep:
                    del spec[group][k]
        del spec["state"]
        return spec

    class UAVBSTask(TaskClass):
        """The UAV-BS placement env (config: ``scenario``, ``overrides``, ``max_steps``,
        ``fresh``). Fresh layouts: env copy k of the c-th get_env_fun call gets the seed
        ``seed + 1000 c + k``, so the copies run different layouts, reproducibly; else every copy
        runs the seed's (``uavbs-des run --seed seed``'s devices)."""

        def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None, device) -> Callable:
            calls = self.config.setdefault("_calls", [0])
            base = (seed or 0) + 1000 * calls[0]
            calls[0] += 1
            copies = itertools.count()
            scenario, overrides, fresh = self.config["scenario"], self.config["overrides"], self.config["fresh"]
            return lambda: PettingZooWrapper(
                make_adapter(scenario, overrides, fresh),
                return_state=True,
                categorical_actions=True,
                seed=base + next(copies) if fresh else (seed or 0),
                device=device,
            )

        def supports_continuous_actions(self) -> bool:
            return False

        def supports_discrete_actions(self) -> bool:
            return True

        def has_render(self, env) -> bool:
            return False

        def max_steps(self, env) -> int:
            return self.config["max_steps"]

        def group_map(self, env):
            return env.group_map

        def state_spec(self, env):
            return Composite({"state": env.observation_spec["state"].clone()})

        def action_mask_spec(self, env):
            return only(env.observation_spec, self.group_map(env), "action_mask")

        def observation_spec(self, env):
            return only(env.observation_spec, self.group_map(env), "observation")

        def info_spec(self, env):
            return only(env.observation_spec, self.group_map(env), "info")

        def action_spec(self, env):
            return env.full_action_spec

        @staticmethod
        def env_name() -> str:
            return "uavbs_des"

    class CurveCallback(Callback):
        """One curve row per collected batch: cumulative agent steps, decisions and CPU time, and
        the outcomes of the episodes that ended in it (:func:`batch_row`)."""

        def __init__(self) -> None:
            super().__init__()
            self.rows: list[dict[str, Any]] = []
            self.start = time.process_time()

        def on_batch_collected(self, batch) -> None:
            done = self.rows[-1] if self.rows else {"agent_steps": 0, "decisions": 0}
            r = batch_row(batch)
            r["agent_steps"] += done["agent_steps"]
            r["decisions"] += done["decisions"]
            self.rows.append(r | {"cpu_s": time.process_time() - self.start, "kind": "train", "point": len(self.rows)})

    for cls in (UAVBSTask, CurveCallback):
        cls.__qualname__ = cls.__name__
        globals()[cls.__name__] = cls
    return UAVBSTask, CurveCallback


# --- one MARL run --------------------------------------------------------------------------------


@dataclass
class Sizes:
    """How a run is batched (BenchMARL's experiment keys; frames are env steps)."""

    frames_per_batch: int = 2000
    n_envs: int = 4
    minibatch: int = 400
    minibatch_iters: int = 15  # 3 passes over a batch, as BenchMARL's 45 x 400 over 6000
    eval_episodes: int = 5
    lr: float = 5e-5  # BenchMARL's default


QUICK = Sizes(frames_per_batch=100, n_envs=2, minibatch=50, minibatch_iters=2, eval_episodes=1)


def batch_row(batch, group: str = "uav") -> dict[str, float]:
    """Decisions and outcomes of one collected batch: the episodes that ended in it."""
    flying = batch[group, "info", "flying"]  # of the observation each action was taken on
    end = batch["next", group, "info", "episode_end"][..., 0] > 0.5
    cf = batch["next", group, "info", "placement_connected_fraction"][..., 0][end].numpy()
    kj = batch["next", group, "info", "placement_energy_kj"][..., 0][end].numpy()
    placed = ~np.isnan(cf)
    return {
        "agent_steps": int(flying.numel()),
        "decisions": int(flying.sum().item()),
        "episodes": int(end.sum().item()),
        "placed": int(placed.sum()),
        "placement_connected_fraction": float(cf[placed].mean()) if placed.any() else math.nan,
        "placement_energy_kj": float(kj[placed].mean()) if placed.any() else math.nan,
    }


def run_marl(
    method: str, scenario: str, seed: int, budget: int, sizes: Sizes, overrides: dict, folder: Path, fresh: bool
):
    """Train ``method`` on ``scenario`` for ``budget`` agent steps (``fresh``: new layouts each
    episode); the curve's rows."""
    import torch
    from benchmarl.algorithms import IppoConfig, MappoConfig, QmixConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from uavbs_des.env import parallel_env

    torch.set_num_threads(1)  # reproducible, and CPU time is the axis
    probe = parallel_env(scenario, overrides, keep_agents=True)
    n_slots, max_steps = len(probe.possible_agents), probe.unwrapped.scenario["learning.max_steps"]
    task_cls, curve_cls = marl_classes()
    task = task_cls(
        name=scenario.replace("/", "_").upper(),
        config={"scenario": scenario, "overrides": overrides, "max_steps": max_steps, "fresh": fresh},
    )
    algorithm = {"mappo": MappoConfig, "ippo": IppoConfig, "qmix": QmixConfig}[method].get_from_yaml()
    cfg = ExperimentConfig.get_from_yaml()
    frames = max(sizes.frames_per_batch, budget // n_slots // sizes.frames_per_batch * sizes.frames_per_batch)
    cfg.max_n_frames = frames
    cfg.on_policy_collected_frames_per_batch = cfg.off_policy_collected_frames_per_batch = sizes.frames_per_batch
    cfg.on_policy_n_envs_per_worker = cfg.off_policy_n_envs_per_worker = sizes.n_envs
    cfg.on_policy_minibatch_size, cfg.on_policy_n_minibatch_iters = sizes.minibatch, sizes.minibatch_iters
    cfg.off_policy_train_batch_size, cfg.off_policy_n_optimizer_steps = sizes.minibatch, sizes.minibatch_iters
    cfg.off_policy_memory_size = max(10 * sizes.frames_per_batch, 10_000)
    cfg.lr = sizes.lr
    cfg.loggers, cfg.create_json, cfg.render, cfg.evaluation = [], False, False, False
    cfg.checkpoint_interval, cfg.checkpoint_at_end = 0, False
    cfg.save_folder = str(folder)
    curve = curve_cls()
    exp = Experiment(
        task=task,
        algorithm_config=algorithm,
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=seed,
        config=cfg,
        callbacks=[curve],
    )
    exp.run()
    rows = curve.rows
    last = rows[-1]
    # The trained policy, whole episodes on the test env's own seeds: greedy (its most likely
    # action, DQLSI's kind of evaluation) and then sampled (the policy as PPO learns it: a
    # distribution, whose exploring episodes the curve shows). Greedy first, so that adding the
    # sampled one left the greedy rows of earlier runs as they were.
    for kind, exploration in (("eval", ExplorationType.DETERMINISTIC), ("eval_sampled", ExplorationType.RANDOM)):
        with torch.no_grad(), set_exploration_type(exploration):
            outcome = []
            for _ in range(sizes.eval_episodes):
                td = exp.test_env.rollout(max_steps=max_steps + 1, policy=exp.policy, break_when_any_done=True)
                outcome.append(batch_row(td))
        cf = [o["placement_connected_fraction"] for o in outcome if o["placed"]]
        kj = [o["placement_energy_kj"] for o in outcome if o["placed"]]
        rows.append(
            {
                "kind": kind,
                "point": len(rows),
                "agent_steps": last["agent_steps"],
                "decisions": last["decisions"],
                "cpu_s": last["cpu_s"],
                "episodes": sum(o["episodes"] for o in outcome),
                "placed": len(cf),
                "placement_connected_fraction": float(np.mean(cf)) if cf else math.nan,
                "placement_energy_kj": float(np.mean(kj)) if kj else math.nan,
            }
        )
    return [
        r | {"scenario": scenario, "method": method, "seed": seed, "layout": "fresh" if fresh else "fixed"}
        for r in rows
    ]


# --- DQLSI from its outputs ----------------------------------------------------------------------


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def decisions_of(agent_row: dict[str, str], period_s: float) -> int:
    """The decisions of one agent in one episode, from its episodes.csv row: ``steps`` counts
    the periods it held at its goal too, which are no decisions; an agent that reached its goal
    at ``goal_time_s`` decided once a period until then. Exact without start jitter and clock
    drift, as in the paper's scenarios (checked against the UAV records on 20 episodes of both
    benchmark scenarios)."""
    goal = float(agent_row["goal_time_s"])
    return int(agent_row["steps"]) if math.isnan(goal) else round(goal / period_s)


def run_dqlsi(
    scenario: str, seed: int, episodes: int, overrides: Sequence[str], folder: Path, eval_episodes: int, fresh: bool
):
    """``uavbs-des run`` of DQLSI (``overrides``: ``--set`` items; ``fresh``: new layouts each
    episode); one curve row per learning episode, one eval row."""
    out = folder / f"dqlsi-{scenario.replace('/', '_')}-{seed}"
    overrides = [*overrides, f"devices.fresh_layout_each_episode={str(fresh).lower()}"]
    sets = [a for item in overrides for a in ("--set", item)]
    cmd = [sys.executable, "-m", "uavbs_des", "run", scenario, "--seed", str(seed), "--episodes", str(episodes)]
    cmd += ["--set", f"learning.eval_episodes={eval_episodes}", *sets, "--out", str(out), "--quiet", "--overwrite"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, check=True, cwd=ROOT)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    overall, agents = read_csv(out / "overall.csv"), read_csv(out / "episodes.csv")
    period = load_scenario(shipped.resolve(scenario), overrides)["uavs.decision_period_s"]
    steps: dict[int, int] = {}  # agent steps (periods flown) per episode, held ones included
    chosen: dict[int, int] = {}  # decisions per episode
    for a in agents:
        ep = int(a["episode"])
        steps[ep] = steps.get(ep, 0) + int(a["steps"])
        chosen[ep] = chosen.get(ep, 0) + decisions_of(a, period)
    total = sum(steps.values())
    rows, agent_steps, decisions, spent = [], 0, 0, 0.0
    for o in overall:
        ep = int(o["episode"])
        agent_steps += steps[ep]
        decisions += chosen[ep]
        spent += cpu * steps[ep] / total  # the run's CPU time, spread by the periods simulated
        cf, kj = float(o["placement_connected_fraction"]), float(o["placement_energy_kj"])
        if o["phase"] == "learn":
            rows.append(
                {
                    "kind": "train",
                    "point": ep,
                    "agent_steps": agent_steps,
                    "decisions": decisions,
                    "cpu_s": spent,
                    "episodes": 1,
                    "placed": int(not math.isnan(cf)),
                    "placement_connected_fraction": cf,
                    "placement_energy_kj": kj,
                }
            )
    ev = [o for o in overall if o["phase"] == "eval"]
    placed = [o for o in ev if not math.isnan(float(o["placement_connected_fraction"]))]
    cf = [float(o["placement_connected_fraction"]) for o in placed]
    kj = [float(o["placement_energy_kj"]) for o in placed]
    last = rows[-1]
    rows.append(
        {
            "kind": "eval",
            "point": len(rows),
            "agent_steps": last["agent_steps"],
            "decisions": last["decisions"],
            "cpu_s": last["cpu_s"],
            "episodes": len(ev),
            "placed": len(cf),
            "placement_connected_fraction": float(np.mean(cf)) if cf else math.nan,
            "placement_energy_kj": float(np.mean(kj)) if kj else math.nan,
        }
    )
    return [
        r | {"scenario": scenario, "method": "dqlsi", "seed": seed, "layout": "fresh" if fresh else "fixed"}
        for r in rows
    ]


# --- outputs -------------------------------------------------------------------------------------


def method_label(method: str, reward: str) -> str:
    """The method's name in curves.csv: ``ippo`` with Eq. 8, ``ippo+level`` with the level
    reward; DQLSI always learns with Eq. 8 (its paper's reward)."""
    return method if method == "dqlsi" or reward == "eq8" else f"{method}+{reward}"


def run_key(row: dict[str, Any]) -> tuple[str, int, str, str]:
    """(scenario, seed, method, layout) of a curve row."""
    return row["scenario"], int(row["seed"]), row["method"], row["layout"]


def typed(row: dict[str, str]) -> dict[str, Any]:
    """A row of curves.csv with its numbers as numbers."""
    ints = ("seed", "point", "agent_steps", "decisions", "episodes", "placed")
    floats = ("cpu_s", "placement_connected_fraction", "placement_energy_kj")
    return row | {k: int(row[k]) for k in ints} | {k: float(row[k]) for k in floats}


def csv_text(rows: Sequence[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k]) for k in COLUMNS})
    return buf.getvalue()


def smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Running mean over ``window`` points (NaNs skipped), the same length."""
    out = np.full(len(y), np.nan)
    for i in range(len(y)):
        part = y[max(0, i - window + 1) : i + 1]
        part = part[~np.isnan(part)]
        if len(part):
            out[i] = part.mean()
    return out


#: "Near its final level": the running mean of a run's learning curve (the figure's) within 2
#: points of the mean over the last fifth of its training rows.
PLATEAU_TOLERANCE = 0.02
#: "Levelled off" (a plateau): over the seeds, the last fifth's mean rises less than 1 point above the
#: fifth before it -- the upper end of the 95 % interval of the mean rise is below this; "still rising"
#: when its lower end is above 0 (:func:`plateau_verdict`).
PLATEAU_RISE = 0.01


def plateau(train: Sequence[dict[str, Any]], window: int) -> tuple[float, int, float]:
    """(final level, decisions, CPU s) of one run's learning curve: the level is the mean of the
    running mean over its last fifth; the first row within PLATEAU_TOLERANCE of it gives the
    decisions and CPU time to come near it. Whether the curve has levelled off there is
    :func:`last_rise`'s question."""
    y = smooth(np.array([r["placement_connected_fraction"] for r in train], dtype=float), window)
    level = float(np.nanmean(y[-max(1, len(y) // 5) :]))
    i = int(np.argmax(y >= level - PLATEAU_TOLERANCE))
    return level, int(train[i]["decisions"]), float(train[i]["cpu_s"])


def last_rise(train: Sequence[dict[str, Any]], window: int) -> float:
    """How much the running mean of a learning curve rose over its last fifth: the mean of its
    last fifth minus that of the fifth before (fraction; NaN with fewer than 5 rows)."""
    y = smooth(np.array([r["placement_connected_fraction"] for r in train], dtype=float), window)
    k = len(y) // 5
    if k < 1:
        return math.nan
    return float(np.nanmean(y[-k:]) - np.nanmean(y[-2 * k : -k]))


def plateau_verdict(rises: Sequence[float]) -> str:
    """Whether a method's curves have levelled off, from their :func:`last_rise` over the seeds:
    ``levelled`` when the 95 % Student-t interval of the mean rise lies below PLATEAU_RISE,
    ``still rising`` when it lies above 0, else ``open``; ``?`` below two seeds."""
    mean, h, n = t_interval(rises)
    if n < 2 or math.isnan(h):
        return "?"
    if mean + h < PLATEAU_RISE:
        return "levelled"
    return "still rising" if mean - h > 0 else "open"


def mean_ci(x: Sequence[float], digits: int = 3, signed: bool = False) -> str:
    """'mean +- 95 % Student-t half-width' over the finite values."""
    mean, h, n = t_interval(x)
    sign = "+" if signed else ""
    if n == 0:
        return "n/a"
    if n == 1:
        return f"{mean:{sign}.{digits}f}"
    return f"{mean:{sign}.{digits}f} +- {h:.{digits}f}"


def paired_points(rows: Sequence[dict[str, Any]], scenario: str, method: str, kind: str = "eval") -> dict[int, float]:
    """Per seed of ``method`` on ``scenario``: its ``kind`` evaluation (``eval``: greedy,
    ``eval_sampled``) minus DQLSI's greedy one on the same seed, in points of connected
    fraction at placement; seeds without a DQLSI run are left out."""
    con = "placement_connected_fraction"
    base = {
        r["seed"]: r[con] for r in rows if r["scenario"] == scenario and r["method"] == "dqlsi" and r["kind"] == "eval"
    }
    return {
        r["seed"]: 100 * (r[con] - base[r["seed"]])
        for r in rows
        if r["scenario"] == scenario and r["method"] == method and r["kind"] == kind and r["seed"] in base
    }


#: The trivial baselines shown beside the methods (uavbs_des.trivial), in their order.
TRIVIAL_SHOWN = ("forward", "hover", "random", "best_constant")


def trivial_label(name: str, best: str) -> str:
    """A trivial baseline's name in the tables and figures."""
    const = best.removeprefix("constant_")
    return f"best constant ({const})" if name == "best_constant" else name


def best_trivial(trivial: Sequence[Any], scenario: str) -> tuple[str, dict[int, float]]:
    """The best trivial baseline of ``scenario`` (uavbs_des.trivial.best_baseline): its label and
    its connected fraction at placement per seed; ("", {}) without trivial outcomes."""
    from uavbs_des.trivial import best_baseline

    if not any(o.scenario == scenario for o in trivial):
        return "", {}
    name, per_seed = best_baseline(trivial, scenario)
    return ("random" if name == "random" else f"best constant ({name.removeprefix('constant_')})"), per_seed


def summary_markdown(rows: Sequence[dict[str, Any]], trivial: Sequence[Any] = ()) -> str:
    """Per scenario and method, over its seeds: the greedy evaluation (connected fraction at
    placement, and minus DQLSI's and minus the best trivial baseline's on the same seed, in
    points), the sampled one (MARL methods), the energy to placement, the learning curve's final
    level (its last fifth), how much it still rose over that fifth and whether it had levelled
    off (:func:`plateau_verdict`), the decisions and CPU time to come within 2 points of that
    level (medians over the seeds), and what a run cost. ``trivial``: outcomes of :mod:`uavbs_des.trivial` on the
    same scenarios and seeds; the trivial baselines get rows of their own."""
    from uavbs_des.trivial import best_constant, named

    head = (
        "| scenario | method | seeds | greedy: connected at placement | greedy - DQLSI, paired (points) "
        "| greedy - best trivial, paired (points) "
        "| sampled actions: connected | greedy: energy to placement (kJ) | learning curve: last fifth (exploring) "
        "| last fifth minus the fifth before (points; levelled: below "
        f"{100 * PLATEAU_RISE:g}, rising: above 0, at 95 %) "
        "| decisions to within 2 points of it (median) | CPU s to it (median) | decisions / CPU s per run |\n|"
        + "---|" * 13
        + "\n"
    )
    con = "placement_connected_fraction"
    out = []
    for scen in sorted({r["scenario"] for r in rows} | {o.scenario for o in trivial}):
        here = [r for r in rows if r["scenario"] == scen]
        top, base = best_trivial(trivial, scen)
        dq = {r["seed"]: r[con] for r in here if r["method"] == "dqlsi" and r["kind"] == "eval"}

        def pick(method: str, kind: str, here: list[dict[str, Any]] = here) -> dict[int, dict[str, Any]]:
            return {r["seed"]: r for r in here if r["method"] == method and r["kind"] == kind}

        for m in sorted({r["method"] for r in here}, key=lambda m: (m != "dqlsi", m)):
            ev, sampled = pick(m, "eval"), pick(m, "eval_sampled")
            seeds = sorted(ev)
            diff = [d for _, d in sorted(paired_points(here, scen, m).items())] if m != "dqlsi" else []
            vs_trivial = list(_paired({s: ev[s][con] for s in seeds}, base).values())
            train = [[r for r in here if r["method"] == m and r["seed"] == s and r["kind"] == "train"] for s in seeds]
            window = 5 if m == "dqlsi" else 3
            plats = [plateau(t, window) for t in train]
            rises = [last_rise(t, window) for t in train]
            rise = f"{mean_ci([100 * r for r in rises], 1, signed=True)}: {plateau_verdict(rises)}"
            out.append(
                f"| {scen} | {m} | {len(seeds)} | {mean_ci([ev[s][con] for s in seeds])} "
                f"| {mean_ci(diff, 1, signed=True) if diff else ''} "
                f"| {mean_ci(vs_trivial, 1, signed=True) if vs_trivial else ''} "
                f"| {mean_ci([sampled[s][con] for s in seeds if s in sampled]) if sampled else ''} "
                f"| {mean_ci([ev[s]['placement_energy_kj'] for s in seeds], 1)} "
                f"| {mean_ci([p[0] for p in plats])} | {rise} "
                f"| {np.median([p[1] for p in plats]):,.0f} "
                f"| {np.median([p[2] for p in plats]):.1f} "
                f"| {np.mean([ev[s]['decisions'] for s in seeds]):,.0f} "
                f"/ {np.mean([ev[s]['cpu_s'] for s in seeds]):.1f} |"
            )
        if not any(o.scenario == scen for o in trivial):
            continue
        best = best_constant(trivial, scen)
        shown = named([o for o in trivial if o.scenario == scen])
        for name in TRIVIAL_SHOWN:
            per = {o.seed: o for o in shown if o.policy == name}
            seeds = sorted(per)
            cf = {s: per[s].placement_connected_fraction for s in seeds}
            vs_dq = list(_paired(cf, dq).values())
            vs_top = list(_paired(cf, base).values())
            out.append(
                f"| {scen} | trivial: {trivial_label(name, best)} | {len(seeds)} | {mean_ci(list(cf.values()))} "
                f"| {mean_ci(vs_dq, 1, signed=True) if vs_dq else ''} "
                f"| {mean_ci(vs_top, 1, signed=True) if vs_top else ''} "
                f"|  | {mean_ci([per[s].placement_energy_kj for s in seeds], 1)} |  |  |  |  |  |"
            )
    note = ""
    if trivial:
        note = (
            "\nTrivial baselines (uavbs_des.trivial): every UAV forward, hovering where it started, uniformly random "
            "among the actions its mask allows, or the constant action with the highest mean here (chosen on these "
            "seeds); each on the seed's devices, the env as it is (the goal terminates), 5 episodes a seed. "
            '"best trivial" is the best of them by mean, each method read against it on the same seeds.\n'
        )
    return head + "\n".join(out) + "\n" + note


def _paired(method: dict[int, float], base: dict[int, float]) -> dict[int, float]:
    """``method`` minus ``base`` per seed both have, in points (uavbs_des.trivial.paired)."""
    from uavbs_des.trivial import paired

    return paired(method, base)


def figure_png(rows: Sequence[dict[str, Any]], trivial: Sequence[Any] = ()) -> bytes:
    """Rows: connected fraction at placement, energy to placement; columns: each scenario
    against decisions and against CPU time. One line per (method, seed); DQLSI smoothed over 5
    episodes, the MARL methods over 3 batches; the greedy evaluation as a marker at the end; the
    best trivial baseline's mean over the seeds (``trivial``, uavbs_des.trivial) as a dashed
    horizontal line, uniform random's as a dotted one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    scenarios = sorted({r["scenario"] for r in rows})
    methods = sorted({r["method"] for r in rows})
    colours = dict(zip(methods, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    fig, axes = plt.subplots(2, 2 * len(scenarios), figsize=(5.2 * 2 * len(scenarios), 7.5), squeeze=False)
    metrics = (("placement_connected_fraction", "connected fraction at placement"),
               ("placement_energy_kj", "energy to placement (kJ, all UAVs)"))  # fmt: skip
    for si, scen in enumerate(scenarios):
        for xi, (xkey, xlabel) in enumerate((("decisions", "agent decisions"), ("cpu_s", "CPU time (s)"))):
            for mi, (ykey, ylabel) in enumerate(metrics):
                ax = axes[mi, 2 * si + xi]
                for (m, s), group in itertools.groupby(
                    sorted((r for r in rows if r["scenario"] == scen), key=lambda r: (r["method"], r["seed"])),
                    key=lambda r: (r["method"], r["seed"]),
                ):
                    group = list(group)
                    train = [r for r in group if r["kind"] == "train"]
                    ev = [r for r in group if r["kind"] == "eval"]
                    x = np.array([r[xkey] for r in train], dtype=float)
                    y = smooth(np.array([r[ykey] for r in train], dtype=float), 5 if m == "dqlsi" else 3)
                    ax.plot(
                        x,
                        y,
                        color=colours[m],
                        lw=1.2,
                        alpha=0.85,
                        label=m if s == min(r["seed"] for r in group) else None,
                    )
                    for r in ev:
                        ax.plot(r[xkey], r[ykey], marker="*", ms=11, color=colours[m], ls="none")
                    for r in (r for r in group if r["kind"] == "eval_sampled"):
                        ax.plot(r[xkey], r[ykey], marker="o", ms=7, mfc="none", color=colours[m], ls="none")
                top, base = best_trivial(trivial, scen)
                rand = [o.placement_connected_fraction for o in trivial if o.scenario == scen and o.policy == "random"]
                if mi == 0 and base:
                    ax.axhline(float(np.nanmean(list(base.values()))), color="black", ls="--", lw=1.0,
                               label=f"trivial: {top}")  # fmt: skip
                if mi == 0 and rand and top != "random":
                    ax.axhline(float(np.nanmean(rand)), color="grey", ls=":", lw=1.0, label="trivial: random")
                ax.set_xscale("log")
                ax.xaxis.set_minor_formatter(NullFormatter())  # decades only: the minor labels overlap
                ax.set_xlabel(xlabel)
                ax.set_ylabel(ylabel)
                ax.set_title(f"{scen}", fontsize=10)
                ax.grid(alpha=0.3)
                if mi == 0:
                    ax.set_ylim(0, 1)
    uniq: dict[str, Any] = {}
    for ax in axes[0]:  # every scenario's best trivial baseline may differ
        handles, labels = ax.get_legend_handles_labels()
        uniq |= {lab: h for lab, h in zip(labels, handles, strict=True) if lab not in uniq}
    fig.legend(uniq.values(), uniq.keys(), loc="upper center", ncol=min(len(uniq), 7), frameon=False)
    fig.text(0.5, 0.005, "lines: learning (exploring) episodes, running mean; stars: greedy evaluation after learning; "
             "circles: sampled actions (MARL methods); dashed/dotted: trivial baselines' means over the seeds",
             ha="center", fontsize=9, wrap=True)  # fmt: skip
    fig.tight_layout(rect=(0, 0.02, 1, 0.95))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    return buf.getvalue()


#: The margin of "within 2 points of DQLSI" (points of connected fraction at placement).
MARGIN_POINTS = 2.0


def paired_png(rows: Sequence[dict[str, Any]], trivial: Sequence[Any] = ()) -> bytes:
    """:func:`paired_figure` as PNG bytes."""
    import matplotlib.pyplot as plt

    fig = paired_figure(rows, trivial)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    return buf.getvalue()


def paired_figure(rows: Sequence[dict[str, Any]], trivial: Sequence[Any] = ()):
    """One panel per scenario: for each MARL method, its greedy (filled) and sampled (hollow)
    evaluation minus DQLSI's greedy one, seed by seed (points), with the mean and its 95 %
    Student-t interval (bars; the numbers under the method), against 0 and the margin
    -MARGIN_POINTS; with ``trivial`` (uavbs_des.trivial), the best trivial baseline minus DQLSI
    the same way, in a column of its own (grey). The y range is the seeds' (an interval of few
    seeds may run off it). The caption is wrapped to the figure's width."""
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios = sorted({r["scenario"] for r in rows})
    methods = sorted({r["method"] for r in rows} - {"dqlsi"})
    palette = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colours = dict(zip(sorted({r["method"] for r in rows}), palette, strict=False))
    columns = methods + (["trivial"] if trivial else [])
    colours["trivial"] = "grey"
    width = max(6.0, 1.0 + 2.2 * max(1, len(columns)) * len(scenarios))
    fig, axes = plt.subplots(1, len(scenarios), figsize=(width, 5.0), squeeze=False, sharey=True)
    lowest, highest = -MARGIN_POINTS, 0.0
    for ax, scen in zip(axes[0], scenarios, strict=True):
        ticks = []
        top, base = best_trivial(trivial, scen)
        dq = {r["seed"]: r["placement_connected_fraction"] for r in rows
              if r["scenario"] == scen and r["method"] == "dqlsi" and r["kind"] == "eval"}  # fmt: skip
        for mi, m in enumerate(columns):
            label = [f"trivial: {top}" if m == "trivial" else m]
            for ki, (kind, name) in enumerate((("eval", "greedy"), ("eval_sampled", "sampled"))):
                if m == "trivial":
                    v = np.array(list(_paired(base, dq).values()) if kind == "eval" else [])
                else:
                    v = np.array(list(paired_points(rows, scen, m, kind).values()))
                if not len(v):
                    continue
                lowest, highest = min(lowest, float(v.min())), max(highest, float(v.max()))
                x0 = mi + (ki - 0.5) * 0.4
                spread = np.linspace(-0.1, 0.1, len(v)) if len(v) > 1 else np.zeros(1)
                fill = colours[m] if kind == "eval" else "none"
                ax.plot(x0 + spread, v, "o", ms=4.5, color=colours[m], mfc=fill, alpha=0.8)
                mean, h, n = t_interval(v)
                ax.errorbar(x0 + 0.16, mean, yerr=None if math.isnan(h) else h, fmt="_", ms=12, color="black",
                            capsize=4, lw=1.4)  # fmt: skip
                label.append(f"{name}: {mean:+.1f}" + ("" if math.isnan(h) else f" +- {h:.1f}") + f" ({n})")
            ticks.append("\n".join(label))
        ax.axhline(0.0, color="grey", lw=0.8)
        ax.axhline(-MARGIN_POINTS, color="black", lw=0.8, ls="--")
        ax.set_xticks(range(len(columns)), ticks, fontsize=8)
        ax.set_xlim(-0.6, len(columns) - 0.4)
        ax.set_title(scen, fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    axes[0, 0].set_ylim(lowest - 3.0, highest + 3.0)
    axes[0, 0].set_ylabel("minus DQLSI on the same seed\n(points of connected fraction at placement)")
    caption = (
        "filled: greedy (the declared evaluation); hollow: sampled actions; bars: mean and 95 % "
        f"Student-t interval (seeds); dashed: -{MARGIN_POINTS:g} points"
        + ("; grey: the best trivial baseline (no learning) minus DQLSI" if trivial else "")
    )
    lines = textwrap.wrap(caption, width=int(width * 15))  # about 15 characters an inch at 8 pt
    fig.text(0.5, 0.01, "\n".join(lines), ha="center", va="bottom", fontsize=8)
    fig.tight_layout(rect=(0, 0.02 + 0.035 * len(lines), 1, 1))
    return fig


def trivial_outcomes(rows: Sequence[dict[str, Any]], path: Path, overrides: dict[str, Any], fresh: bool, episodes: int):
    """The trivial baselines (uavbs_des.trivial: random and every constant) on every (scenario,
    seed) the rows evaluate, with the runs' ``--set`` overrides and layout, ``episodes`` episodes a
    seed; those already in ``path`` (a trivial.csv of an earlier call with the same settings) are
    kept, the others run (through the run API: the env's numbers, no PettingZoo needed) and the
    file is rewritten. Cheap: about 0.02 CPU s an episode at the paper's size."""
    from uavbs_des.models.trivial import CONSTANTS
    from uavbs_des.trivial import evaluate, outcomes_csv, read_outcomes

    over = overrides | {"devices.fresh_layout_each_episode": fresh}
    kept = read_outcomes(path) if path.is_file() else []
    have = {(o.scenario, o.policy, o.seed): o for o in kept if o.episodes == episodes}
    wanted = sorted({(r["scenario"], int(r["seed"])) for r in rows if r["kind"] == "eval"})
    out = []
    for scenario, seed in wanted:
        for name in ("random", *CONSTANTS):
            o = have.get((scenario, name, seed))
            out.append(o if o is not None else evaluate(scenario, name, seed, episodes, over, through="run"))
    write_atomic(path, outcomes_csv(out))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", choices=(*METHODS, "dqlsi"), default=["mappo", "ippo", "dqlsi"])
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument(
        "--budget", type=int, default=300_000, help="agent steps per MARL run (env steps x UAV slots): the benchmark's"
    )
    ap.add_argument("--dqlsi-episodes", type=int, default=100, help="DQLSI's learning episodes")
    ap.add_argument(
        "--layout",
        choices=("fixed", "fresh"),
        default="fixed",
        help="fixed: the seed's devices in every episode (DQLSI's task); fresh: new devices each episode, every method",
    )
    ap.add_argument("--reward", default="eq8", help="learning.reward of the MARL runs (DQLSI keeps eq8)")
    ap.add_argument("--lr", type=float, default=Sizes.lr)
    ap.add_argument("--frames-per-batch", type=int, default=Sizes.frames_per_batch)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a scenario override (all runs)")
    ap.add_argument("--out", type=Path, default=Path("runs/bench_marl"))
    ap.add_argument("--quick", action="store_true", help="tiny batches and runs: a smoke test, not a result")
    ap.add_argument("--resume", action="store_true", help="keep the runs already in OUT/curves.csv, run the others")
    args = ap.parse_args(argv)
    # scipy for the summary's intervals, which every run ends with (DQLSI alone too)
    require("scipy", *(("benchmarl", "torchrl") if any(m in METHODS for m in args.methods) else ()))
    from uavbs_des.models.config import parse_overrides

    common = parse_overrides(args.set)
    sizes = QUICK if args.quick else Sizes(frames_per_batch=args.frames_per_batch)
    sizes.lr = args.lr
    fresh = args.layout == "fresh"
    args.out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    if args.resume and (args.out / "curves.csv").is_file():
        rows = [typed(r) for r in read_csv(args.out / "curves.csv")]
        print(f"kept {len({run_key(r) for r in rows})} runs of {args.out / 'curves.csv'}")
    done = {run_key(r) for r in rows}
    with tempfile.TemporaryDirectory(dir=args.out) as tmp:
        for scenario, seed, method in itertools.product(args.scenarios, args.seeds, args.methods):
            label = method_label(method, args.reward)
            if (scenario, seed, label, args.layout) in done:
                continue
            if method == "dqlsi":
                rows += run_dqlsi(scenario, seed, args.dqlsi_episodes, args.set, Path(tmp), sizes.eval_episodes, fresh)
            else:
                marl = common | {"learning.reward": args.reward}
                run = run_marl(method, scenario, seed, args.budget, sizes, marl, Path(tmp), fresh)
                rows += [r | {"method": label} for r in run]
            ev = next(r for r in reversed(rows) if r["kind"] == "eval")
            sampled = [r for r in rows[-2:] if r["kind"] == "eval_sampled"]
            print(
                f"{scenario} seed {seed} {label}: {ev['decisions']} decisions, {ev['cpu_s']:.1f} CPU s; "
                f"greedy: connected {ev['placement_connected_fraction']:.3f} at placement, "
                f"{ev['placement_energy_kj']:.1f} kJ"
                + (f"; sampled: {sampled[0]['placement_connected_fraction']:.3f}" if sampled else ""),
                flush=True,
            )
            write_atomic(args.out / "curves.csv", csv_text(rows))  # as it goes: a long run can be read
    trivial = trivial_outcomes(rows, args.out / "trivial.csv", common, fresh, sizes.eval_episodes)
    write_atomic(args.out / "bench_marl.png", figure_png(rows, trivial))
    write_atomic(args.out / "bench_marl_paired.png", paired_png(rows, trivial))
    write_atomic(args.out / "summary.md", summary_markdown(rows, trivial))
    print(f"wrote {args.out / 'curves.csv'}, {args.out / 'trivial.csv'}, {args.out / 'summary.md'}, "
          f"{args.out / 'bench_marl.png'} and {args.out / 'bench_marl_paired.png'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
