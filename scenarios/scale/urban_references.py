"""The grid start and the interference-free ceiling of the scale scenarios, free space against the
urban air-to-ground channel with four channels (docs/SCALE.md, "The urban channel").

    python scenarios/scale/urban_references.py [--seeds 0 1 2] [--sizes 16 64 200]

For each size N and seed: the device layout at t = 0 of ``scale/nN`` (the same layout in
``scale/nN_urban``: only [channel] differs), the UAVs at the grid start, and the connected fraction
there with the simulator's association (strongest SINR, gamma_th, the cap) -- and at the launch
line (``uavs.start = "line"``), where the UAVs still have to spread -- under four channels:
``scale/nN`` (the paper's free space, one channel), ``nN`` with ``channel.channels = 4``,
``nN_urban`` with ``channel.channels = 1``, and ``nN_urban`` (urban, four channels); and each
one's interference-free ceiling (the devices whose best SNR reaches gamma_th with the other
UAVs' interference removed, the cap ignored). Prints a markdown table; pure numpy, one process.

    python scenarios/scale/urban_references.py --hotspots [--sizes 16 64]

Devices in hot spots instead (``devices.placement = "clusters"``: 4 spots of sigma 100 m, and 8
of 150 m), where the grid start is not the answer: the grid start, k-means over the altitudes a
UAV can hold (2 restarts), IS (Mozaffari) solved once from the grid and a hill climb on the
devices served from k-means (1,500 evaluations at 16 UAVs, 1,000 at 64: a lower bound of what is
reachable), free space and one channel against ``scale/nN_urban``.

    python scenarios/scale/urban_references.py --learn scale/n16_hotspots [...] --seeds 200 201 ... \
        [--variants dqlsi is_mozaffari hold ...] [--out runs/issue36] [--figure PNG] [--no-run]

The learners on a shipped setting (``scale/n16_hotspots``, ``n64_hotspots``, ``n16_urban_line``),
on seeds no doc used before: each variant of :data:`VARIANTS` through ``uavbs-des run`` (one run at
a time, resumable: a run whose ``summary.json`` exists is read back), ``hold`` (every UAV holds
where it starts: the trivial ``hover`` policy on the run API, 5 episodes) and the controller's
references on each seed's devices at t = 0 (``OUT/<setting>/references.csv``). Prints a table:
connected at placement, learning minus its start (paired by seed: the connected fraction at
t = 0, the start, from the run's own samples), the fraction of the gap between the start and the
hill climb closed, the share of IS (Mozaffari)'s fraction, energy and time to placement.
``scale/n64_hotspots@4`` takes the first 4 seeds of ``--seeds``; ``--no-run`` reads back the runs
done and runs none; ``--figure`` draws every setting's learning curves (docs/SCALE.md).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import time
from pathlib import Path

import numpy as np

from uavbs_des.models import reference as R
from uavbs_des.models.config import load_scenario
from uavbs_des.models.initial_layout import initial_devices, start_positions
from uavbs_des.models.streams import stream
from uavbs_des.trivial import evaluate as evaluate_trivial

HERE = Path(__file__).resolve().parent
#: (label, scenario file, overrides)
CHANNELS = (
    ("free space, 1 channel (scale/nN)", "n{n}.toml", []),
    ("free space, 4 channels", "n{n}.toml", ["channel.channels=4"]),
    ("urban, 1 channel", "n{n}_urban.toml", ["channel.channels=1", 'channel.assignment="reuse"']),
    ("urban, 4 channels (scale/nN_urban)", "n{n}_urban.toml", []),
)


#: The hot spots: (label, overrides).
HOTSPOTS = (
    ("4 spots, sigma 100 m", ['devices.placement="clusters"', "devices.clusters=4", "devices.cluster_sigma_m=100.0"]),
    ("8 spots, sigma 150 m", ['devices.placement="clusters"', "devices.clusters=8", "devices.cluster_sigma_m=150.0"]),
)
#: Hill-climb evaluations per size.
HILL_BUDGET = {16: 1500, 64: 1000}


def hotspots(sizes: list[int], seeds: list[int]) -> None:
    """The references of hot-spot layouts (see the module)."""
    print("| UAVs | devices | channel | grid start | k-means | IS (Mozaffari) | hill climb | seeds |")
    print("|---|---|---|---|---|---|---|---|")
    for n in sizes:
        for spots, placement in HOTSPOTS:
            for label, name, over in (CHANNELS[0], CHANNELS[3]):
                got: dict[str, list[float]] = {}
                t0 = time.process_time()
                for seed in seeds:
                    p = load_scenario(HERE / name.format(n=n), [*over, *placement, f"seed={seed}"]).params
                    xy = np.vstack(initial_devices(p, seed))
                    grid = start_positions(p, seed)
                    radio = p.radio_for(seed).of_uavs(range(len(grid)))
                    u = p.uavs
                    hs = R.altitudes(u.altitude_min_m, u.altitude_max_m, u.vertical_step_m)
                    km = R.kmeans_placement(xy, u.count, radio, hs, stream(seed, "reference", "kmeans"), restarts=2)
                    lo = np.array([0.0, 0.0, u.altitude_min_m])
                    hi = np.array([p.area.width_m, p.area.height_m, u.altitude_max_m])
                    hc = R.hill_climb(
                        xy,
                        km.positions_m,
                        radio,
                        lo,
                        hi,
                        vertical_step_m=u.vertical_step_m,
                        max_evaluations=HILL_BUDGET[n],
                    )
                    found = {
                        "grid": R.served(xy, grid, radio) / len(xy),
                        "kmeans": km.fraction,
                        "mozaffari": R.mozaffari_placement(xy, grid, radio, hs).fraction,
                        "hill_climb": hc.fraction,
                    }
                    for k, v in found.items():
                        got.setdefault(k, []).append(v)
                cells = " | ".join(f"{100 * np.mean(v):.1f} %" for v in got.values())
                print(f"| {n} | {spots} | {label.replace('nN', f'n{n}')} | {cells} | {', '.join(map(str, seeds))} |")
                print(f"<!-- {n} {spots} {label}: {time.process_time() - t0:.0f} CPU s -->", flush=True)


#: The methods and learner variants of ``--learn``, by name: the ``--set`` overrides of each
#: (``hold`` is not a run: the trivial ``hover`` policy). One thing changed at a time.
VARIANTS = {
    "dqlsi": [],
    "is_mozaffari": ['method="is_mozaffari"'],
    "hold": None,
    "patience_5": ["learning.goal_patience_steps=5"],
    "patience_20": ["learning.goal_patience_steps=20"],
    "patience_40": ["learning.goal_patience_steps=40"],
    "goal_cap": ['learning.goal="cap"'],
    "locality": ['learning.neighbour_state="locality"'],
    "cooperation_600": ["learning.cooperation_range_m=600.0"],
    "hear_all": ["broadcast.range_m=inf"],
    "reward_level": ['learning.reward="level"'],
    "reward_team": ['learning.reward="team"'],
    "episodes_300": ["learning.episodes=300"],
}
#: The hill climb's budget of evaluations for --learn, per size (a lower bound of the reachable).
LEARN_HILL_BUDGET = {16: 1500, 64: 1000}  # each of the three climbs


def seed_references(scenario: Path, seed: int) -> dict[str, float]:
    """The controller's references on the devices at t = 0 of ``scenario`` and ``seed``: its own
    start, the grid, k-means over the altitudes, IS (Mozaffari) from the start, the best of three hill
    climbs (from k-means, from IS and from the start), and the interference-free ceiling of the
    climb's placement (fractions)."""
    p = load_scenario(scenario, [f"seed={seed}"]).params
    xy = np.vstack(initial_devices(p, seed))
    start = start_positions(p, seed)
    grid = start_positions(load_scenario(scenario, [f"seed={seed}", 'uavs.start="grid"']).params, seed)
    radio = p.radio_for(seed).of_uavs(range(len(start)))
    u = p.uavs
    hs = R.altitudes(u.altitude_min_m, u.altitude_max_m, u.vertical_step_m)
    km = R.kmeans_placement(xy, u.count, radio, hs, stream(seed, "reference", "kmeans"), restarts=2)
    lo = np.array([0.0, 0.0, u.altitude_min_m])
    hi = np.array([p.area.width_m, p.area.height_m, u.altitude_max_m])
    budget = LEARN_HILL_BUDGET.get(u.count, 1000)
    mz = R.mozaffari_placement(xy, start, radio, hs)
    # The climb from each of k-means, IS (Mozaffari) and the start; the best is kept (from k-means
    # alone, a seed's climb can end below what a learner places from the start).
    climbs = [
        R.hill_climb(xy, s, radio, lo, hi, vertical_step_m=u.vertical_step_m, max_evaluations=budget)
        for s in (km.positions_m, mz.positions_m, start)
    ]
    hc = max(climbs, key=lambda c: c.fraction)
    return {
        "start": R.served(xy, start, radio) / len(xy),
        "grid": R.served(xy, grid, radio) / len(xy),
        "kmeans": km.fraction,
        "mozaffari": mz.fraction,
        "hill_climb": hc.fraction,
        "ceiling": R.noise_limited_fraction(xy, hc.positions_m, radio),
    }


def run_outcome(dest: Path) -> dict[str, float]:
    """A finished run's outcome: the evaluation episodes at placement (summary.json), the start
    (the connected fraction at t = 0 of the first evaluation episode, samples.csv), and the learning
    curve (connected at placement per learning episode, overall.csv)."""
    s = json.loads((dest / "summary.json").read_text())
    with open(dest / "samples.csv", newline="") as f:
        start = next(float(r["connected_fraction"]) for r in csv.DictReader(f) if r["phase"] == "eval")
    with open(dest / "overall.csv", newline="") as f:
        curve = [float(r["placement_connected_fraction"] or "nan") for r in csv.DictReader(f) if r["phase"] == "learn"]
    pl = s["placement"]
    return {
        "placed": float(pl["connected_fraction"] if pl["connected_fraction"] is not None else math.nan),
        "energy_kj": float(pl["energy_kj"] if pl["energy_kj"] is not None else math.nan),
        "time_s": float(pl["time_s"] if pl["time_s"] is not None else math.nan),
        "start": start,
        "curve": curve,
    }


def _ci(x: list[float]) -> tuple[float, float]:
    """Mean and 95 % half-width (Student t, scipy's quantile) over the finite values."""
    a = np.asarray([v for v in x if math.isfinite(v)], dtype=float)
    if len(a) < 2:
        return (float(a.mean()) if len(a) else math.nan), math.nan
    from scipy.stats import t as student

    return float(a.mean()), float(student.ppf(0.975, len(a) - 1) * a.std(ddof=1) / math.sqrt(len(a)))


def _fmt(m: float, h: float, scale: float = 100.0, unit: str = " %", digits: int = 1, sign: str = "") -> str:
    if not math.isfinite(m):
        return "--"
    body = f"{scale * m:{sign}.{digits}f}" + (f" ± {scale * h:.{digits}f}" if math.isfinite(h) else "")
    return body + unit


def learn(setting: str, seeds: list[int], variants: list[str], out: Path, run: bool = True) -> dict:
    """Run (or resume) the variants of ``setting`` on ``seeds`` and print their table (see the module).
    ``setting@k`` takes the first k seeds; with ``run`` False, only the runs done are read back."""
    setting, _, first = setting.partition("@")
    seeds = seeds[: int(first)] if first else seeds
    scenario = HERE / f"{setting.removeprefix('scale/')}.toml"
    base = out / scenario.stem
    base.mkdir(parents=True, exist_ok=True)
    refs_path = base / "references.csv"
    refs: dict[int, dict[str, float]] = {}
    if refs_path.exists():
        with open(refs_path, newline="") as f:
            refs = {int(r.pop("seed")): {k: float(v) for k, v in r.items()} for r in csv.DictReader(f)}
    for seed in seeds:
        if seed not in refs:
            t0 = time.process_time()
            refs[seed] = seed_references(scenario, seed)
            print(f"<!-- references {scenario.stem} seed {seed}: {time.process_time() - t0:.0f} CPU s -->", flush=True)
            cols = ["seed", *refs[seed]]
            lines = [",".join(cols)] + [",".join([str(s)] + [repr(v) for v in refs[s].values()]) for s in sorted(refs)]
            refs_path.write_text("\n".join(lines) + "\n")
    got: dict[str, dict[int, dict]] = {}
    for name in variants:
        over = VARIANTS[name]
        for seed in seeds:
            if over is None:  # hold at the start: the trivial hover policy, on the run API
                cache = base / f"hold-{seed}.json"
                if not cache.exists() and not run:
                    continue
                if not cache.exists():
                    o = evaluate_trivial(load_scenario(scenario), "hover", seed, 5, {"seed": seed}, through="run")
                    row = {"placed": o.placement_connected_fraction, "energy_kj": o.placement_energy_kj}
                    cache.write_text(json.dumps(row))
                row = json.loads(cache.read_text())
                got.setdefault(name, {})[seed] = {**row, "start": refs[seed]["start"], "time_s": math.nan, "curve": []}
                continue
            dest = base / f"{name}-{seed}"
            if not (dest / "summary.json").exists() and not run:
                continue
            if not (dest / "summary.json").exists():
                cmd = ["uavbs-des", "run", str(scenario), "--seed", str(seed), "--out", str(dest), "--overwrite"]
                cmd += ["--quiet", *[a for kv in over for a in ("--set", kv)]]
                print("+", " ".join(cmd), flush=True)
                subprocess.run(cmd, check=True)
            got.setdefault(name, {})[seed] = run_outcome(dest)
    print_learn_table(setting, seeds, got, refs)
    return {"runs": got, "refs": refs}


def curves_figure(results: dict[str, dict], path: Path) -> None:
    """The learning curves of each setting of ``results`` (setting -> :func:`learn`'s result): per
    learner, connected at placement per learning episode, the mean over the seeds, and as lines the
    start, hold at the start, IS (Mozaffari) in the simulator and the controller's hill climb."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(4.6 * len(results), 3.6), squeeze=False)
    for ax, (setting, res) in zip(axes[0], results.items(), strict=True):
        runs, refs = res["runs"], res["refs"]
        seeds = sorted(refs)
        for name, by_seed in runs.items():
            curves = [r["curve"] for r in by_seed.values() if r["curve"]]
            if not curves or len(curves[0]) < 2:
                continue
            n = min(len(c) for c in curves)
            y = 100 * np.nanmean(np.array([c[:n] for c in curves]), axis=0)
            ax.plot(np.arange(n), y, lw=1.0, label=f"{name}, learning ({len(curves)} seeds)")
        flat = {
            "start (t = 0)": ([refs[s]["start"] for s in seeds], "grey", ":"),
            "hold at the start": ([r["placed"] for r in runs.get("hold", {}).values()], "k", ":"),
            "IS (Mozaffari), simulator": (
                [r["placed"] for r in runs.get("is_mozaffari", {}).values()],
                "tab:red",
                "--",
            ),
            "hill climb (controller)": ([refs[s]["hill_climb"] for s in seeds], "tab:green", "-."),
        }
        for label, (v, col, ls) in flat.items():
            if v:
                ax.axhline(100 * float(np.mean(v)), color=col, ls=ls, lw=1.1, label=label)
        ax.set_title(setting, fontsize=9)
        ax.set_xlabel("learning episode")
        ax.set_ylabel("connected at placement (%)")
        ax.set_ylim(0, 105)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="best", framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def print_learn_table(setting: str, seeds: list[int], got: dict, refs: dict) -> None:
    """The table of :func:`learn`: one row per variant, paired by seed."""
    print(f"\n{setting}, seeds {', '.join(map(str, seeds))}: references at the controller (devices at t = 0)\n")
    names = ("start", "grid", "kmeans", "mozaffari", "hill_climb", "ceiling")
    print("| " + " | ".join(names) + " |\n|" + "---|" * len(names))
    print("| " + " | ".join(_fmt(*_ci([refs[s][k] for s in seeds])) for k in names) + " |\n")
    is_runs = got.get("is_mozaffari", {})
    print(
        "| variant | seeds | connected at placement | minus DQLSI's (paired) | learning minus its start "
        "| gap closed, start to hill climb (by seed) | % of IS (Mozaffari) | energy to placement, all UAVs "
        "| energy / IS's | time to placement |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    dqlsi = got.get("dqlsi", {})
    for name, runs in got.items():
        ss = [s for s in seeds if s in runs]
        placed = [runs[s]["placed"] for s in ss]
        gain = [runs[s]["placed"] - runs[s]["start"] for s in ss]
        # the gap closed: the gains over the gaps, summed over the seeds (a seed whose start is near
        # the climb would weigh as much as any other in a mean of ratios); by seed, its range
        room = [refs[s]["hill_climb"] - runs[s]["start"] for s in ss]
        by_seed = [g / r for g, r in zip(gain, room, strict=True) if r > 1e-9]
        pooled = sum(gain) / sum(room) if sum(room) > 1e-9 else math.nan
        gap = f"{100 * pooled:.0f} % ({100 * min(by_seed):.0f} to {100 * max(by_seed):.0f})" if by_seed else "--"
        both = [s for s in ss if s in is_runs]
        of_is = [runs[s]["placed"] / is_runs[s]["placed"] for s in both if is_runs[s]["placed"] > 0]
        kj = [runs[s]["energy_kj"] for s in ss]
        kj_is = [runs[s]["energy_kj"] / is_runs[s]["energy_kj"] for s in both if is_runs[s]["energy_kj"] > 0]
        t = [runs[s]["time_s"] for s in ss]
        paired = [runs[s]["placed"] - dqlsi[s]["placed"] for s in ss if s in dqlsi]
        vs = "--" if name == "dqlsi" else _fmt(*_ci(paired), unit=" points", sign="+")
        print(
            f"| {name} | {len(ss)} | {_fmt(*_ci(placed))} | {vs} | {_fmt(*_ci(gain), unit=' points', sign='+')} | "
            f"{gap} | {_fmt(*_ci(of_is), digits=0)} | {_fmt(*_ci(kj), 1.0, ' kJ', 0)} | "
            f"{_fmt(*_ci(kj_is), 1.0, ' x', 2)} | {_fmt(*_ci(t), 1.0, ' s', 0)} |",
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--sizes", type=int, nargs="+", default=None)
    ap.add_argument("--hotspots", action="store_true", help="the hot-spot layouts' references")
    ap.add_argument("--learn", nargs="+", default=None, help="settings' learners, e.g. scale/n16_hotspots")
    ap.add_argument("--figure", default=None, help="--learn: draw the learning curves into this PNG")
    ap.add_argument("--no-run", action="store_true", help="--learn: run nothing, read back the runs done")
    ap.add_argument("--variants", nargs="+", default=["dqlsi", "is_mozaffari", "hold"], choices=list(VARIANTS))
    ap.add_argument("--out", default="runs/issue36", help="--learn: folder of the runs (default runs/issue36)")
    args = ap.parse_args()
    if args.learn:
        results = {
            s.partition("@")[0]: learn(s, args.seeds, args.variants, Path(args.out), not args.no_run)
            for s in args.learn
        }
        if args.figure:
            curves_figure(results, Path(args.figure))
            print("wrote", args.figure)
        return
    if args.hotspots:
        hotspots(args.sizes or [16, 64], args.seeds)
        return
    args.sizes = args.sizes or [16, 64, 200]
    print("| UAVs | channel | grid start: connected | interference-free ceiling | launch line: connected | seeds |")
    print("|---|---|---|---|---|---|")
    for n in args.sizes:
        for label, name, over in CHANNELS:
            got, ceil, line = [], [], []
            t0 = time.process_time()
            for seed in args.seeds:
                p = load_scenario(HERE / name.format(n=n), [*over, f"seed={seed}"]).params
                xy = np.vstack(initial_devices(p, seed))
                xyz = start_positions(p, seed)
                radio = p.radio_for(seed).of_uavs(range(len(xyz)))
                got.append(R.served(xy, xyz, radio) / len(xy))
                ceil.append(R.noise_limited_fraction(xy, xyz, radio))
                q = load_scenario(HERE / name.format(n=n), [*over, f"seed={seed}", 'uavs.start="line"']).params
                line.append(R.served(xy, start_positions(q, seed), radio) / len(xy))
            print(
                f"| {n} | {label.replace('nN', f'n{n}')} | {100 * np.mean(got):.1f} % "
                f"({', '.join(f'{100 * g:.1f}' for g in got)}) | {100 * np.mean(ceil):.1f} % | "
                f"{100 * np.mean(line):.1f} % | "
                f"{', '.join(map(str, args.seeds))} |",
                flush=True,
            )
            print(f"<!-- {n} {label}: {time.process_time() - t0:.1f} CPU s -->", flush=True)


if __name__ == "__main__":
    main()
