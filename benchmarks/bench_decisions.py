"""Agent decisions per second, SimPy events per decision, time and peak memory of the DES,
beside a plain synchronous loop, at the paper's size and at swarm sizes.

    python benchmarks/bench_decisions.py [--case paper|50x10k|200x100k|1000x1M]
                                         [--episodes E] [--steps S] [--repeat K]
                                         [--plain | --no-plain] [--tight] [--shared]
                                         [--baseline-tree DIR] [--set KEY=VALUE ...]
                                         [--uavs N] [--devices M]

Cases (each one command that prints a table):

* ``paper`` -- ``scenarios/paper/dynamic_even_rw.toml`` as it is (4 UAVs, 400 devices, half
  mobile): E learning episodes plus one evaluation episode, whole episodes. ``--scenario``
  times another base scenario (the plain loop only with random-walk devices).
* ``50x10k``, ``200x100k``, ``1000x1M`` -- N UAVs and M devices, half of them mobile (random
  walk), on a square area scaled to keep the paper's density of 400 devices per km^2 (5 km,
  15.8 km and 50 km sides); the UAVs start on a regular grid over the area at the lowest
  altitude, the broadcast range is 2 km (a locality of a few neighbours) and the DQLSI state
  covers the neighbours within it (``learning.neighbour_state = "locality"``); E learning
  episodes and one evaluation episode of S steps per agent (no battery runs out that soon).

Every timing runs in a fresh Python process (so its peak memory is its own), the variants
interleaved and the best of K kept, because the machine is shared: compare ratios within one
run, not absolute numbers across runs. Columns: agent decisions per CPU second and per wall
second, SimPy events scheduled per decision, wall and CPU time of the best run and the CPU
time of its episode setups (building the worlds: included in the rates), the process's peak
resident memory (max RSS) over its runs, and the Q-table states created per decision.

The DES variant is the run API's episode loop (:func:`uavbs_des.run.run_episode`: all actors,
the monitor's samples, episode setup included). The ``plain`` reference is a synchronous numpy
loop doing the same work per step -- the same models (association, Zeng power, DQLSI policy,
Eq. 8 reward, the network samples), devices moved vectorised every step, every agent's score
shared instantly -- but no SimPy, no channel, no batteries that die mid-step.

``--tight`` adds the plain loop's work written as tight as we could (scalar Python for the
UAVs, the same calls of the shared models): what a loop with no event machinery costs.
``--shared`` runs each variant once more with its calls of the shared models timed (the
policies' ``act`` and ``learn``, the association, the network samples' functions) and prints
them per decision, with the most a loop that makes the same calls at no cost of its own could
reach against the plain loop: the plain loop's time per decision over the variant's shared time.

``--via cli`` (or ``--via both``) times what a user runs instead of (or beside) the run API's
episode loop: the ``uavbs-des run`` command with the same scenario and overrides, default
options, in a fresh process from the interpreter's start to its exit (imports, the start
check, the outputs written included); its CPU time, peak RSS and decisions (the ``steps`` of
its ``episodes.csv``) are the ``cli`` variant's.

``--baseline-tree DIR`` adds the DES variants (``des``, ``cli``) run from another checkout (e.g.
the commit before the speed-ups, ``git archive 28f14b7 | tar -x -C DIR``), interleaved with this
one, for before-and-after figures measured side by side; the plain and tight loops, the
references, run from this tree only.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

from plain_loops import plain_loop, tight_loop  # noqa: E402  (its sibling: the references)

ROOT = Path(__file__).resolve().parents[1]
#: The base scenario of every case (``--scenario``), relative to the tree timed.
PAPER = "scenarios/paper/dynamic_even_rw.toml"
#: The paper's density: 400 devices on 1 km^2.
DEVICES_PER_KM2 = 400.0
#: The broadcast range (m) of the swarm-size cases: the agents' locality.
LOCALITY_M = 2000.0

#: case -> (UAVs, devices, default steps per agent, default learning episodes, plain loop by default)
CASES: dict[str, tuple[int | None, int | None, int | None, int, bool]] = {
    "paper": (None, None, None, 3, True),
    "50x10k": (50, 10_000, 40, 1, True),
    "200x100k": (200, 100_000, 10, 1, False),
    "1000x1M": (1000, 1_000_000, 2, 1, False),
}


def scale_overrides(n_uavs: int, n_devices: int, steps: int, locality_state: bool, grid: bool = True) -> list[str]:
    """The ``--set`` overrides of a swarm-size case: N UAVs on a grid (or, ``grid`` False, all
    on the default launch line: evenly spaced on the southern border), M devices (half mobile) at the paper's
    density, a 2 km broadcast range."""
    side = 1000.0 * math.sqrt(n_devices / DEVICES_PER_KM2)
    cols = math.ceil(math.sqrt(n_uavs))
    rows = math.ceil(n_uavs / cols)
    starts = [
        [round((j % cols + 0.5) * side / cols, 3), round((j // cols + 0.5) * side / rows, 3), 200.0]
        for j in range(n_uavs)
    ]
    out = [
        f"uavs.count={n_uavs}",
        f"area.width_m={side}",
        f"area.height_m={side}",
        f"devices.static={n_devices // 2}",
        f"devices.mobile={n_devices - n_devices // 2}",
        f"broadcast.range_m={LOCALITY_M}",
        f"learning.max_steps={steps}",
    ]
    # The border start puts every UAV on the launch line (not the base file's few positions,
    # which may lie outside a smaller area).
    out.append(f"uavs.start_positions_m={json.dumps(starts if grid else [])}")
    if locality_state:
        out.append('learning.neighbour_state="locality"')
    return out


# --- the child process: one timing ---------------------------------------------------------


def _load(overrides: list[str], base: str = PAPER):
    from uavbs_des.models import checks, config

    key = config.SCHEMA["uavs.count"]
    n = next((int(o.split("=", 1)[1]) for o in overrides if o.startswith("uavs.count=")), 1)
    try:
        key.check(n)
    except ValueError:
        # An older tree caps uavs.count (28f14b7: 64): lift the cap to measure it at swarm size.
        config.SCHEMA["uavs.count"] = config.Key(checks.integer(1), key.default, key.unit, key.doc)
    # An older tree has no learning.neighbour_state: it runs with its full-neighbour state.
    overrides = [o for o in overrides if o.split("=", 1)[0] in config.SCHEMA]
    return config.load_scenario(base, overrides)


def des(scenario) -> dict:
    """Run the scenario's episodes through the run API's episode loop; returns the counts."""
    from actors.world import World
    from uavbs_des.run import make_policies

    seed = scenario["seed"]
    policies = make_policies(scenario, seed)
    decisions = events = 0
    setup = 0.0
    n_learn = scenario["learning.episodes"]
    for ep in range(n_learn + scenario["learning.eval_episodes"]):
        # uavbs_des.run.run_episode, with the episode setup (building the world) timed apart.
        for p in policies:
            p.begin_episode(ep, ep < n_learn)
        t = time.process_time()
        world = World(scenario.params, seed, ep, policies, scenario["output.trace_messages"])
        setup += time.process_time() - t
        world.run()
        decisions += sum(u.record.steps for u in world.uavs)
        events += next(world.env._eid)  # SimPy's counter of scheduled events (private, benchmark only)
    states = sum(len(p.q) for p in policies if hasattr(p, "q"))
    return {"decisions": decisions, "events": events, "q_states": states, "setup_cpu_s": setup}


#: The shared models' calls every variant makes for the same work: (module, class or None, name).
SHARED_CALLS = (
    ("uavbs_des.models.qlearning", "DQLSIPolicy", "act"),
    ("uavbs_des.models.qlearning", "DQLSIPolicy", "learn"),
    ("uavbs_des.models.downlink", None, "serve"),  # the association: associate() calls it too
    ("uavbs_des.models.downlink", None, "area_covered_km2"),
    ("uavbs_des.models.metrics", None, "connected_fraction"),
    ("uavbs_des.models.metrics", None, "jain_fairness"),
)


def instrument() -> dict[str, float]:
    """Time every call of :data:`SHARED_CALLS` (wall seconds, by name), wherever it was imported."""
    import importlib

    spent: dict[str, float] = {}

    def timed(label, f):
        def g(*args, **kwargs):
            t = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                spent[label] = spent.get(label, 0.0) + time.perf_counter() - t

        return g

    for module, cls, name in SHARED_CALLS:
        owner = importlib.import_module(module)
        owner = getattr(owner, cls) if cls else owner
        f = getattr(owner, name)
        g = timed(f"{cls}.{name}" if cls else name, f)
        setattr(owner, name, g)
        if cls is None:  # also where it was imported by name (actors/world.py, the monitor)
            for m in list(sys.modules.values()):
                if getattr(m, name, None) is f:
                    setattr(m, name, g)
    return spent


def cli_run(tree: Path, overrides: list[str], base: str) -> dict:
    """Time ``uavbs-des run BASE --set ...`` from ``tree``, a fresh process from start to exit.

    The command as a user types it (``python -m uavbs_des`` is the ``uavbs-des`` entry point),
    default options but ``--quiet``, outputs to a scratch folder; CPU time and peak RSS from
    the kernel's accounting of that process (``os.wait4``), decisions from its episodes.csv.
    """
    import csv
    import tempfile

    with tempfile.TemporaryDirectory(prefix="bench_cli-") as scratch:
        out = Path(scratch) / "run"
        argv = [sys.executable, "-m", "uavbs_des", "run", base]
        for o in overrides:
            argv += ["--set", o]
        argv += ["--out", str(out), "--quiet"]
        env = {**os.environ, "PYTHONPATH": str(tree)}
        wall = time.perf_counter()
        proc = subprocess.Popen(argv, cwd=tree, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - wall
        stdout, stderr = proc.stdout.read(), proc.stderr.read()
        proc.stdout.close()
        proc.stderr.close()
        if os.waitstatus_to_exitcode(status) != 0:
            raise SystemExit(f"error: uavbs-des run from {tree} failed:\n{stderr[-3000:]}{stdout[-1000:]}")
        with open(out / "episodes.csv", newline="") as f:
            decisions = sum(int(r["steps"]) for r in csv.DictReader(f))
    return {
        "decisions": decisions,
        "events": 0,
        "q_states": 0,
        "setup_cpu_s": 0.0,
        "wall_s": wall,
        "cpu_s": usage.ru_utime + usage.ru_stime,
        "max_rss_mib": usage.ru_maxrss / 1024,
        "warnings": [line for line in stderr.splitlines() if line.startswith("warning:")],
    }


def child(spec: dict) -> dict:
    """One timing in this process (its tree is first on sys.path)."""
    scenario = _load(spec["overrides"], spec["scenario"])
    import actors.world  # noqa: F401  (imports are not timed)
    import uavbs_des.run  # noqa: F401

    fn = {"des": des, "plain": plain_loop, "tight": tight_loop}[spec["variant"]]
    spent = instrument() if spec.get("shared") else None
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn(scenario)
    if spent is not None:
        out["shared_s"] = spent
    out["wall_s"] = time.perf_counter() - wall
    out["cpu_s"] = time.process_time() - cpu
    out["max_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


# --- the parent: interleaved timings and the table -----------------------------------------


def in_fresh_process(script: str, tree: Path, spec: dict, what: str) -> dict:
    """Run ``script --child SPEC`` in a fresh Python process with ``tree`` first on its path
    (so it times that checkout) and return the JSON of its last line of output."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    proc = subprocess.run(
        [sys.executable, str(Path(script).resolve()), "--child", json.dumps(spec)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tree,
    )
    if proc.returncode != 0:
        raise SystemExit(f"error: the {what} from {tree} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run_child(tree: Path, variant: str, overrides: list[str], base: str, shared: bool = False) -> dict:
    if variant == "cli":
        return cli_run(tree, overrides, base)
    spec = {"variant": variant, "overrides": overrides, "scenario": base, "shared": shared}
    return in_fresh_process(__file__, tree, spec, f"{variant} run")


def table(results: dict[str, list[dict]]) -> str:
    head = (
        "| variant | decisions | decisions/CPU-s | decisions/wall-s | events/decision | wall s | CPU s "
        "| setup CPU s | peak RSS MiB | Q states/decision |"
    )
    lines = [head, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, runs in results.items():
        best = min(runs, key=lambda r: r["cpu_s"])
        n = best["decisions"]
        events = f"{best['events'] / n:.2f}" if best["events"] else "-"  # the command's are not counted
        lines.append(
            f"| {name} | {n} | {n / best['cpu_s']:.0f} | {n / best['wall_s']:.0f} "
            f"| {events} | {best['wall_s']:.2f} | {best['cpu_s']:.2f} | {best['setup_cpu_s']:.2f} "
            f"| {max(r['max_rss_mib'] for r in runs):.0f} | {best['q_states'] / n:.3f} |"
        )
    return "\n".join(lines)


def shared_table(runs: dict[str, dict]) -> str:
    """Per decision: each variant's time in the shared models' calls, and the bound they set."""
    names = sorted({k for r in runs.values() for k in r["shared_s"]})
    lines = [
        "shared models, one instrumented run each (wall us per decision):",
        f"| variant | total | shared | {' | '.join(names)} | most vs plain |",
        "|---|---:|---:|" + "---:|" * len(names) + "---:|",
    ]
    plain = runs.get("plain")
    for v, r in runs.items():
        n, spent = r["decisions"], r["shared_s"]
        shared = sum(spent.values())
        # A loop making these calls at no cost of its own would take `shared` per decision.
        bound = f"{plain['wall_s'] / plain['decisions'] / (shared / n):.2f} x" if plain else "-"
        cells = " | ".join(f"{1e6 * spent.get(k, 0.0) / n:.1f}" for k in names)
        lines.append(f"| {v} | {1e6 * r['wall_s'] / n:.1f} | {1e6 * shared / n:.1f} | {cells} | {bound} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(CASES), default="paper")
    ap.add_argument(
        "--scenario", default=PAPER, help="base scenario of the case, relative to the checkout (default: %(default)s)"
    )
    ap.add_argument("--episodes", type=int, help="learning episodes (plus 1 evaluation episode in the paper case)")
    ap.add_argument("--steps", type=int, help="decisions per agent per episode (swarm cases)")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many timings of each variant")
    ap.add_argument("--plain", action=argparse.BooleanOptionalAction, default=None, help="also time the plain loop")
    ap.add_argument(
        "--tight",
        action="store_true",
        help="also time the tight loop: the plain loop's work written as tight as we could",
    )
    ap.add_argument(
        "--shared",
        action="store_true",
        help="also time, in one more run of each variant, its calls of the shared models (policies, association, "
        "network samples) and print the most any loop making them could reach against the plain loop",
    )
    ap.add_argument("--baseline-tree", type=Path, help="also time the variants from this checkout, interleaved")
    ap.add_argument(
        "--via",
        choices=("api", "cli", "both"),
        default="api",
        help="time the DES through the run API's episode loop (des), the uavbs-des run command (cli), or both",
    )
    ap.add_argument("--uavs", type=int, help="override the case's number of UAVs (tiny test runs)")
    ap.add_argument("--devices", type=int, help="override the case's number of devices (tiny test runs)")
    ap.add_argument(
        "--state",
        choices=("locality", "all"),
        default="locality",
        help="neighbour part of the DQLSI state in the swarm cases (learning.neighbour_state)",
    )
    ap.add_argument(
        "--start",
        choices=("grid", "border"),
        default="grid",
        help="swarm cases: UAVs start on a grid over the area, or spread on the southern border",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a scenario override for every variant (repeatable), e.g. learning.goal='\"none\"'",
    )
    ap.add_argument("--json", type=Path, help="also write the case and every timing to this JSON file")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return

    n, m, steps, episodes, plain = CASES[args.case]
    episodes = args.episodes or episodes
    plain = plain if args.plain is None else args.plain
    if _load([], str(ROOT / args.scenario))["devices.mobility"] != "random_walk":
        # The plain and tight loops move their devices by random walk: not the same work.
        if args.plain or args.tight:
            ap.error(f"--plain and --tight move devices by random walk; {args.scenario} does not")
        plain = False
    if n is None:
        overrides = [f"learning.episodes={episodes}", "learning.eval_episodes=1"]
        if args.steps:
            overrides.append(f"learning.max_steps={args.steps}")
        what = f"{args.scenario}: {episodes} learning + 1 evaluation episodes"
    else:
        n, m, steps = args.uavs or n, args.devices or m, args.steps or steps
        overrides = [f"learning.episodes={episodes}", "learning.eval_episodes=1"] + scale_overrides(
            n, m, steps, args.state == "locality", grid=args.start == "grid"
        )
        side = math.sqrt(m / DEVICES_PER_KM2)
        what = (
            f"{n} UAVs x {m} devices ({m - m // 2} mobile) on {side:.1f} km x {side:.1f} km, "
            f"{episodes} learning + 1 evaluation episodes of {steps} steps, {args.state} state, {args.start} start"
        )
    overrides += args.set
    if args.set:
        what += f", {' '.join(args.set)}"
    trees = [("", ROOT)] + ([(" @baseline", args.baseline_tree.resolve())] if args.baseline_tree else [])
    kinds = ["des"] * (args.via != "cli") + ["cli"] * (args.via != "api") + ["plain"] * plain + ["tight"] * args.tight
    # The plain and tight loops are this script's own code on this tree's models, the references
    # of every ratio: timed from this tree only (a baseline tree may lack the modules they import).
    variants = [(f"{v}{suffix}", tree, v) for suffix, tree in trees for v in kinds if not suffix or v in ("des", "cli")]
    print(f"case {args.case}: {what}; best of {args.repeat}, interleaved")
    results: dict[str, list[dict]] = {name: [] for name, _, _ in variants}
    for _ in range(args.repeat):
        for name, tree, v in variants:
            results[name].append(run_child(tree, v, overrides, args.scenario))
    print(table(results))
    rate = {k: runs[0]["decisions"] / min(r["cpu_s"] for r in runs) for k, runs in results.items()}
    for name in results:
        for kind in ("des", "cli", "tight"):
            if name.startswith(kind) and name.replace(kind, "plain", 1) in rate:
                ratio = rate[name] / rate[name.replace(kind, "plain", 1)]
                print(f"ratio: {name} reaches {ratio:.2f} x the plain loop")
    if args.shared:
        print(shared_table({v: run_child(ROOT, v, overrides, args.scenario, shared=True) for v in kinds if v != "cli"}))
    for kind in ("des", "cli"):
        if f"{kind} @baseline" in rate:
            print(f"speed-up: {kind} reaches {rate[kind] / rate[kind + ' @baseline']:.2f} x {kind} @baseline")
    for name, runs in results.items():
        for w in sorted({w for r in runs for w in r.get("warnings", [])}):
            print(f"{name}: {w}")
    if args.json:
        sc = _load(overrides, str(ROOT / args.scenario))
        n_uavs, n_devices = sc["uavs.count"], sc["devices.static"] + sc["devices.mobile"]
        case = {"case": args.case, "uavs": n_uavs, "devices": n_devices, "overrides": overrides, "runs": results}
        args.json.write_text(json.dumps(case, indent=1) + "\n")


if __name__ == "__main__":
    main()
