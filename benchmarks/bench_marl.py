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

sys.path.insert(0, str(Path(__file__).resolve().parent))  # its sibling marl_report.py
from marl_report import (  # noqa: E402  (the tables and figures, re-exported)
    COLUMNS,
    csv_text,
    figure_png,
    last_rise,
    method_label,
    paired_figure,
    paired_png,
    paired_points,
    plateau,
    plateau_verdict,
    run_key,
    summary_markdown,
    typed,
)

__all__ = [
    "COLUMNS",
    "csv_text",
    "figure_png",
    "last_rise",
    "method_label",
    "paired_figure",
    "paired_png",
    "paired_points",
    "plateau",
    "plateau_verdict",
    "run_key",
    "summary_markdown",
    "typed",
]

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("paper/static", "paper/dynamic_even_rw")
METHODS = ("mappo", "ippo", "qmix")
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


# --- outputs: benchmarks/marl_report.py ---------------------------------------------------------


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
