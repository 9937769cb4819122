"""benchmarks/bench_marl.py: its env adapter (always: it needs only the rl extra's PettingZoo),
and a tiny-budget run of the whole script where the marl extra (BenchMARL, TorchRL, torch) is
installed (skipped otherwise; CI does not install it)."""

from __future__ import annotations

import csv
import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import needs

from uavbs_des.models.statistics import t_interval

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "bench_marl.py"


def load_script():
    spec = importlib.util.spec_from_file_location("bench_marl", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclass looks its module up
    spec.loader.exec_module(mod)
    return mod


def test_the_adapter_scales_keeps_numbers_and_reports_the_episode_as_run_does():
    needs("pettingzoo")
    from uavbs_des.run import episode_rows

    bench = load_script()
    env = bench.make_adapter("paper/static", {"uavs.battery_j": 4000.0})
    raw = env.env
    obs, infos = env.reset(seed=3)
    assert env.possible_agents == raw.possible_agents and len(obs) == 4
    rng = np.random.default_rng(0)
    steps = 0
    while env.agents:
        for a in env.possible_agents:
            assert obs[a].dtype == np.float32 and 0.0 <= obs[a].min() and obs[a].max() <= 1.0
            assert set(infos[a]) == {"action_mask", *bench.INFO_KEYS, *bench.OUTCOME_KEYS}
        state = env.state()
        assert state.shape == env.state_space.shape and 0.0 <= state.min() and state.max() <= 1.0
        actions = {a: int(rng.choice(np.flatnonzero(infos[a]["action_mask"]))) for a in env.agents}
        obs, rewards, terms, truncs, infos = env.step(actions)
        steps += 1
        end = not env.agents
        for a in env.possible_agents:
            assert infos[a]["episode_end"] == float(end)
            if not end:
                assert math.isnan(infos[a]["placement_connected_fraction"])
    # The step that ends the episode carries its outcome, as overall.csv has it.
    _, row = episode_rows(raw.unwrapped.world, "learn")
    for a in env.possible_agents:
        assert infos[a]["placement_connected_fraction"] == np.float32(row["placement_connected_fraction"])
        assert infos[a]["placement_energy_kj"] == np.float32(row["placement_energy_kj"])
    assert steps > 3 and not math.isnan(row["placement_connected_fraction"])


def read_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def run(out: Path, *methods: str) -> list[dict[str, str]]:
    cmd = [sys.executable, str(SCRIPT), "--quick", "--methods", *methods, "--scenarios", "paper/static",
           "--seeds", "0", "--budget", "800", "--dqlsi-episodes", "2", "--out", str(out)]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return read_rows(out / "curves.csv")


@pytest.mark.slow  # a whole script end to end: python -m pytest -m slow tests/front/test_bench_marl.py
def test_a_tiny_benchmark_runs_draws_and_repeats_its_curve(tmp_path: Path):
    needs("benchmarl")
    needs("torchrl")
    rows = run(tmp_path / "a", "mappo", "dqlsi")
    by = {m: [r for r in rows if r["method"] == m] for m in ("mappo", "dqlsi")}
    # 800 agent steps: 2 batches of 100 x 4, then the greedy and the sampled evaluation
    assert [r["kind"] for r in by["mappo"]] == ["train", "train", "eval", "eval_sampled"]
    assert [r["kind"] for r in by["dqlsi"]] == ["train", "train", "eval"]  # 2 learning episodes
    train = [r for r in by["mappo"] if r["kind"] == "train"]
    assert int(train[-1]["agent_steps"]) == 800
    assert 0 < int(train[0]["decisions"]) < int(train[1]["decisions"]) <= 800
    assert 0 < float(train[0]["cpu_s"]) < float(train[1]["cpu_s"])
    for r in rows:
        cf = float(r["placement_connected_fraction"])
        assert math.isnan(cf) or 0.0 <= cf <= 1.0
    assert int(by["mappo"][-1]["episodes"]) == 1 and int(by["dqlsi"][-1]["episodes"]) == 1
    assert {r["layout"] for r in rows} == {"fixed"}  # the default: the seed's devices, as DQLSI's
    png = tmp_path / "a" / "bench_marl.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert (tmp_path / "a" / "bench_marl_paired.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The same seed gives the same curve (all but the CPU times).
    again = run(tmp_path / "b", "mappo")

    def curve(rs):
        return [{k: v for k, v in r.items() if k != "cpu_s"} for r in rs]

    assert curve(again) == curve(by["mappo"])


def test_the_summary_reads_the_greedy_runs_against_dqlsis_seed_by_seed_and_finds_the_plateau():
    """Built curves: the final level is the mean of the running mean over the last fifth, come
    near at the first row within 2 points of it; a curve has levelled off only if its last fifth
    is less than 1 point above the fifth before; greedy - DQLSI is paired by seed."""
    needs("scipy")
    bench = load_script()

    def run(method, seed, curve, greedy, sampled=None):
        rows = [{"scenario": "paper/static", "method": method, "seed": seed, "layout": "fixed", "kind": "train",
                 "point": i, "agent_steps": 100 * (i + 1), "decisions": 90 * (i + 1), "cpu_s": 1.0 * (i + 1),
                 "episodes": 1, "placed": 1, "placement_connected_fraction": y, "placement_energy_kj": 10.0}
                for i, y in enumerate(curve)]  # fmt: skip
        kinds = [("eval", greedy)] + ([("eval_sampled", sampled)] if sampled is not None else [])
        return rows + [rows[-1] | {"kind": k, "placement_connected_fraction": v} for k, v in kinds]

    flat = [0.5] * 5 + [0.8] * 5  # window 3 (MARL): running means 0.5 x 5, 0.6, 0.7, 0.8 x 3
    level_late = [0.5] * 3 + [0.8] * 7  # running means 0.5 x 3, 0.6, 0.7, 0.8 x 5: flat over the last 2 fifths
    rows = run("dqlsi", 0, [0.8] * 10, 0.80) + run("dqlsi", 1, [0.8] * 10, 0.70)
    rows += run("mappo", 0, flat, 0.85, 0.9) + run("mappo", 1, level_late, 0.80, 0.9)
    level, decisions, cpu = bench.plateau([r for r in rows if r["method"] == "mappo" and r["kind"] == "train"][:10], 3)
    assert level == pytest.approx(0.8) and (decisions, cpu) == (90 * 8, 8.0)  # the 8th row is the first at 0.8
    train = [r for r in rows if r["kind"] == "train" and r["method"] == "mappo"]
    # flat: last fifth 0.8, 0.8; the one before 0.7, 0.8: still rising by 5 points, no plateau
    assert bench.last_rise(train[:10], 3) == pytest.approx(0.05)
    assert bench.last_rise(train[10:], 3) == pytest.approx(0.0) and math.isnan(bench.last_rise(train[:4], 3))
    table = bench.summary_markdown(rows)
    dq, mappo = (next(x for x in table.splitlines() if f"| {m} |" in x) for m in ("dqlsi", "mappo"))
    assert dq.startswith("| paper/static | dqlsi | 2 | 0.750 +- 0.635 |  |  |")  # 12.706 x 0.0707 / sqrt 2
    # greedy - DQLSI by seed: +5 and +10 points: +7.5, half-width 12.706 x 3.536 / sqrt 2 = 31.8;
    # 720 and 540 decisions to within 2 points of the final level; rises of 5 and 0 points:
    # +2.5 +- 31.8, open; DQLSI's flat curves have levelled (0 +- 0)
    assert "| +7.5 +- 31.8 |  | 0.900 +- 0.000 | 10.0 +- 0.0 | 0.800 +- 0.000 | +2.5 +- 31.8: open | 630 |" in mappo
    assert "| +0.0 +- 0.0: levelled |" in dq
    assert bench.plateau_verdict([0.03, 0.035, 0.025]) == "still rising"
    assert bench.plateau_verdict([0.002, 0.0, 0.004]) == "levelled" and bench.plateau_verdict([0.1]) == "?"


def test_a_reward_other_than_eq8_names_the_method_and_is_read_against_dqlsi():
    needs("scipy")
    bench = load_script()
    assert [bench.method_label(m, r) for m, r in (("ippo", "eq8"), ("ippo", "team"), ("dqlsi", "level"))] == [
        "ippo",
        "ippo+team",
        "dqlsi",  # DQLSI learns with Eq. 8 whatever the MARL runs use
    ]
    base = {"scenario": "paper/static", "layout": "fixed", "point": 0, "agent_steps": 100, "decisions": 90,
            "cpu_s": 1.0, "episodes": 1, "placed": 1, "placement_energy_kj": 10.0}  # fmt: skip
    rows = [
        base | {"method": m, "seed": s, "kind": k, "placement_connected_fraction": y}
        for m, s, y in (("dqlsi", 0, 0.8), ("dqlsi", 1, 0.7), ("ippo+team", 0, 0.9), ("ippo+team", 1, 0.9))
        for k in ("train", "eval")
    ]
    line = next(x for x in bench.summary_markdown(rows).splitlines() if "| ippo+team |" in x)
    assert "| 2 | 0.900 +- 0.000 | +15.0 +- 63.5 |" in line  # +10, +20 points: 12.706 x 7.071 / sqrt 2


def trivial_outcomes(values: dict[str, tuple[float, float]]):
    """Built trivial outcomes on paper/static, seeds 0 and 1: every constant at 0.2 unless given."""
    from uavbs_des.models.trivial import CONSTANTS
    from uavbs_des.trivial import Outcome

    cf = {n: (0.2, 0.2) for n in (*CONSTANTS, "random")} | values
    return [Outcome("paper/static", n, s, 5, 5, v[s], 20.0, 30.0) for n, v in cf.items() for s in (0, 1)]


def test_the_summary_reads_every_method_against_the_best_trivial_baseline_and_lists_the_baselines():
    """With trivial outcomes: a column of greedy - best trivial, paired by seed, and a row for each
    of forward, hover, random and the best constant, read against DQLSI and the best baseline."""
    needs("scipy")
    bench = load_script()
    base = {"scenario": "paper/static", "layout": "fixed", "point": 0, "agent_steps": 100, "decisions": 90,
            "cpu_s": 1.0, "episodes": 1, "placed": 1, "placement_energy_kj": 10.0}  # fmt: skip
    rows = [
        base | {"method": m, "seed": s, "kind": k, "placement_connected_fraction": y}
        for m, s, y in (("dqlsi", 0, 0.8), ("dqlsi", 1, 0.7), ("ippo", 0, 0.75), ("ippo", 1, 0.72))
        for k in ("train", "eval")
    ]
    trivial = trivial_outcomes({"constant_forward": (0.70, 0.71), "constant_stationary": (0.4, 0.41)})
    table = bench.summary_markdown(rows, trivial)
    ippo = next(x for x in table.splitlines() if "| ippo |" in x)
    # ippo - DQLSI: -5 and +2 points (12.706 x 4.950 / sqrt 2 = 44.5); ippo - forward: +5 and +1 (25.4)
    assert "| 2 | 0.735 +- 0.191 | -1.5 +- 44.5 | +3.0 +- 25.4 |" in ippo
    lines = {x.split(" | ")[1]: x for x in table.splitlines() if x.startswith("| paper/static | trivial: ")}
    assert list(lines) == ["trivial: forward", "trivial: hover", "trivial: random", "trivial: best constant (forward)"]
    # forward - DQLSI: -10 and +1 points; forward minus the best (itself): 0
    assert "| 0.705 +- 0.064 | -4.5 +- 69.9 | +0.0 +- 0.0 |" in lines["trivial: forward"]
    assert "| 0.405 +- 0.064 | -34.5 +- 69.9 | -30.0 +- 0.0 |" in lines["trivial: hover"]
    assert '"best trivial" is the best of them by mean' in table
    # without trivial outcomes the column is empty and no baseline rows are written
    plain = bench.summary_markdown(rows)
    assert "trivial: " not in plain and "| 2 | 0.735 +- 0.191 | -1.5 +- 44.5 |  |" in plain


def test_the_paired_figure_shows_the_best_trivial_baseline_and_its_caption_fits_one_scenario():
    """One scenario, one method: the caption is wrapped inside the figure (it ran off it at 3.2
    inches), and the best trivial baseline minus DQLSI is a column of its own."""
    needs("scipy")
    bench = load_script()
    base = {"scenario": "paper/static", "layout": "fixed", "point": 0, "agent_steps": 100, "decisions": 90,
            "cpu_s": 1.0, "episodes": 1, "placed": 1, "placement_energy_kj": 10.0}  # fmt: skip
    rows = [base | {"method": m, "seed": s, "kind": "eval", "placement_connected_fraction": y}
            for m, s, y in (("dqlsi", 0, 0.8), ("dqlsi", 1, 0.7), ("ippo", 0, 0.75), ("ippo", 1, 0.72))]  # fmt: skip
    trivial = trivial_outcomes({"constant_forward": (0.70, 0.71)})
    for given in ((), trivial):
        fig = bench.paired_figure(rows, given)
        fig.canvas.draw()
        width = fig.bbox.width
        for text in fig.texts:
            box = text.get_window_extent()
            assert box.x0 >= 0 and box.x1 <= width and box.y0 >= 0, text.get_text()
        ticks = [t.get_text() for t in fig.axes[0].get_xticklabels()]
        assert len(ticks) == 1 + bool(given)
        if given:  # forward - DQLSI: -10, +1 points
            assert ticks[1].startswith("trivial: best constant (forward)\ngreedy: -4.5 +- 69.9 (2)")
    assert bench.paired_png(rows, trivial).startswith(b"\x89PNG")
    assert bench.figure_png([r | {"kind": k} for r in rows for k in ("train", "eval")], trivial).startswith(b"\x89PNG")


def test_the_trivial_baselines_are_run_once_and_kept(tmp_path: Path, monkeypatch):
    """trivial_outcomes runs random and every constant on each (scenario, seed) evaluated, with the
    runs' overrides, keeps what its file holds and runs only what is missing."""
    bench = load_script()
    from uavbs_des import trivial as T

    calls = []
    real = T.evaluate

    def counting(*args, **kwargs):
        calls.append(args[:3])
        return real(*args, **kwargs)

    monkeypatch.setattr(T, "evaluate", counting)
    rows = [
        {"scenario": "paper/static", "seed": 0, "kind": "eval"},
        {"scenario": "paper/static", "seed": 0, "kind": "train"},
    ]
    path = tmp_path / "trivial.csv"
    first = bench.trivial_outcomes(rows, path, {"uavs.battery_j": 20000.0}, False, 1)
    assert len(first) == len(calls) == 8 and {c[1] for c in calls} == {"random", *T.CONSTANTS}
    assert all(o.episodes == 1 and o.placed == 1 for o in first)
    again = bench.trivial_outcomes(rows + [{"scenario": "paper/static", "seed": 1, "kind": "eval"}], path, {}, False, 1)
    assert len(calls) == 16 and again[:8] == first and {c[2] for c in calls[8:]} == {1}
    assert T.read_outcomes(path) == again


def test_the_paired_differences_are_by_seed_and_drawn():
    """paired_points: a method's evaluation minus DQLSI's greedy one on the same seed, in points,
    seeds without a DQLSI run left out; paired_png draws them (a PNG) and t_interval is the
    Student-t half-width the summary prints."""
    needs("scipy")
    bench = load_script()
    base = {"scenario": "paper/static", "layout": "fixed", "point": 0, "agent_steps": 100, "decisions": 90,
            "cpu_s": 1.0, "episodes": 1, "placed": 1, "placement_energy_kj": 10.0}  # fmt: skip
    rows = [base | {"method": "dqlsi", "seed": s, "kind": "eval", "placement_connected_fraction": y}
            for s, y in ((0, 0.80), (1, 0.70))]  # fmt: skip
    runs = ((0, "eval", 0.85), (1, "eval", 0.60), (2, "eval", 0.99), (0, "eval_sampled", 0.90))
    rows += [base | {"method": "ippo", "seed": s, "kind": k, "placement_connected_fraction": y} for s, k, y in runs]
    greedy = bench.paired_points(rows, "paper/static", "ippo")
    assert greedy.keys() == {0, 1}  # seed 2 has no DQLSI run to pair with
    assert greedy[0] == pytest.approx(5.0) and greedy[1] == pytest.approx(-10.0)
    assert bench.paired_points(rows, "paper/static", "ippo", "eval_sampled") == pytest.approx({0: 10.0})
    mean, half, n = t_interval(list(greedy.values()))
    assert (mean, n) == (pytest.approx(-2.5), 2) and half == pytest.approx(12.706 * 10.607 / 2**0.5, rel=1e-3)
    assert math.isnan(t_interval([1.0])[1])
    assert bench.paired_png(rows).startswith(b"\x89PNG")


def test_a_missing_module_of_the_extra_stops_the_script_before_any_run(tmp_path: Path, monkeypatch, capsys):
    """One line naming the module and the extra, status 2, no output folder: checked before any
    run, since every run ends with the summary (scipy) and a MARL run needs BenchMARL."""
    bench = load_script()
    real = bench.importlib.util.find_spec
    monkeypatch.setattr(bench.importlib.util, "find_spec", lambda name: None if name == "scipy" else real(name))
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as stop:
        bench.main(["--methods", "dqlsi", "--seeds", "0", "--out", str(out)])
    assert stop.value.code == 2 and not out.exists()
    assert capsys.readouterr().err.strip() == "error: scipy is missing: pip install -e '.[marl]' (docs/ENV.md)"
