"""The scenario scripts that draw the docs' figures run end to end on tiny versions of their
runs, so they cannot rot (SimPy's habit: examples are executed by the test suite)."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from uavbs_des.models.config import from_mapping

ROOT = Path(__file__).resolve().parents[2]
#: docs/EXTENDING.md's worked examples, in the order of its sections.
EXAMPLES = ("gauss_markov", "altitude_reward")


def run_script(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=600, cwd=cwd)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return proc


@pytest.mark.slow  # whole scripts end to end: .ci/run runs them (python -m pytest -m slow)
def test_comm_cost_figures_script_on_a_tiny_sweep(tmp_path: Path):
    # The study's own sweep file with 2 seeds, 1 learning and 1 evaluation episode of at most 15 steps.
    text = (ROOT / "scenarios/studies/comm_cost.toml").read_text()
    text = text.replace('scenario = "../paper/', f'scenario = "{(ROOT / "scenarios/paper").as_posix()}/')
    text = re.sub(r"^seeds = \d+", "seeds = 2", text, flags=re.M)
    text = re.sub(r'^"learning.episodes" = \d+', '"learning.episodes" = 1', text, flags=re.M)
    text = re.sub(r'^"learning.eval_episodes" = \d+', '"learning.eval_episodes" = 1', text, flags=re.M)
    text = text.replace("[set]\n", '[set]\n"learning.max_steps" = 15\n')
    assert "seeds = 2" in text and '"learning.eval_episodes" = 1' in text and '"learning.max_steps" = 15' in text
    sweep = tmp_path / "tiny.toml"
    sweep.write_text(text)
    figs = tmp_path / "figs"
    script = ROOT / "scenarios/studies/comm_cost_figures.py"
    run_script(str(script), "--sweep", str(sweep), "--out", str(tmp_path / "out"), "--figures", str(figs),
               "--workers", "2", cwd=tmp_path)  # fmt: skip
    pngs = sorted(p.name for p in figs.glob("*.png"))
    assert len(pngs) >= 5 and all((figs / p).stat().st_size > 10_000 for p in pngs), pngs
    assert (tmp_path / "out" / "results.csv").is_file()


@pytest.mark.slow  # whole scripts end to end: .ci/run runs them (python -m pytest -m slow)
def test_disaster_figures_script_on_tiny_runs(tmp_path: Path):
    script = ROOT / "scenarios/disaster/make_figures.py"
    proc = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0 and "--episodes" in proc.stdout
    figs = tmp_path / "figs"
    run_script(str(script), "--episodes", "1", "--out", str(tmp_path / "out"), "--figures", str(figs), cwd=tmp_path)
    stems = sorted(p.stem for p in (ROOT / "scenarios/disaster").glob("*.toml"))
    assert sorted(p.name for p in figs.glob("*.png")) == [f"disaster_{s}.png" for s in stems]
    # The legend names every line: each variant's connectivity and the UAVs flying.
    spec = importlib.util.spec_from_file_location("make_figures", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    folders = {v: tmp_path / "out" / "crowd" / v.replace(" ", "_") for v in mod.VARIANTS}
    fig = mod.draw("crowd", "t", folders, tmp_path / "again.png")
    (legend,) = [a.get_legend() for a in fig.axes if a.get_legend() is not None]
    assert [t.get_text() for t in legend.get_texts()] == [
        "connected, events in every episode",
        "connected, events in the evaluation episodes only",
        "connected, no events",
        "UAVs flying, events in every episode (right axis)",
        "UAVs flying, events in the evaluation episodes only (right axis)",
    ]


@pytest.mark.slow  # whole scripts end to end: .ci/run runs them (python -m pytest -m slow)
def test_benchmarks_run(tmp_path: Path):
    # Timings are printed, never asserted (shared machines are noisy); this only keeps the
    # scripts working.
    bench = str(ROOT / "benchmarks/bench_decisions.py")
    proc = run_script(bench, "--episodes", "1", "--steps", "20", "--repeat", "1", "--tight", "--shared", cwd=tmp_path)
    assert "decisions/CPU-s" in proc.stdout and "ratio: des reaches" in proc.stdout
    assert "ratio: tight reaches" in proc.stdout, proc.stdout
    # The tight loop makes the plain loop's decisions (the same work), and every variant's
    # shared calls take part of its time, so the bound is finite and positive.
    timings, accounts = proc.stdout.split("shared models")
    rows = {line.split("|")[1].strip(): line.split("|") for line in timings.splitlines() if line.startswith("| ")}
    assert rows["tight"][2] == rows["plain"][2], proc.stdout
    rows = {line.split("|")[1].strip(): line.split("|") for line in accounts.splitlines() if line.startswith("| ")}
    for v in ("des", "plain", "tight"):
        total, shared = float(rows[v][2]), float(rows[v][3])
        assert 0 < shared < total and rows[v][-2].strip().endswith("x"), proc.stdout
    # Every swarm case, on tiny inputs; one also against a baseline tree (here the same tree).
    for case in ("50x10k", "200x100k", "1000x1M"):
        tiny = ["--case", case, "--uavs", "5", "--devices", "400", "--steps", "3", "--repeat", "1"]
        extra = ["--plain", "--baseline-tree", str(ROOT)] if case == "200x100k" else ["--no-plain"]
        if case == "1000x1M":  # an override for every variant: the agents' episodes are not cut short
            extra += ["--set", 'learning.goal="none"']
        proc = run_script(bench, *tiny, *extra, cwd=tmp_path)
        rows = [line for line in proc.stdout.splitlines() if line.startswith("| des") or line.startswith("| plain")]
        assert f"case {case}: 5 UAVs x 400 devices (200 mobile)" in proc.stdout, proc.stdout
        assert ('learning.goal="none"' in proc.stdout) == (case == "1000x1M"), proc.stdout
        # des, plain and des @baseline: the plain loop (the reference) runs from this tree only
        assert len(rows) == (3 if case == "200x100k" else 1) and "plain @baseline" not in proc.stdout, proc.stdout
        # 5 agents x 3 steps x (1 learning + 1 evaluation episode)
        assert all(line.split("|")[2].strip() == "30" for line in rows), proc.stdout
    # Through the command too: uavbs-des run makes the same decisions as the run API's loop.
    for start in ("grid", "border"):
        proc = run_script(bench, "--case", "200x100k", "--uavs", "4", "--devices", "300", "--steps", "3",
                          "--repeat", "1", "--via", "both", "--start", start, cwd=tmp_path)  # fmt: skip
        lines = [line.split("|") for line in proc.stdout.splitlines() if line.startswith("| ")]
        rows = {cells[1].strip(): cells for cells in lines}
        assert rows["cli"][2] == rows["des"][2] and int(rows["des"][2]) > 0, proc.stdout
        assert f"{start} start" in proc.stdout, proc.stdout
    run_script(bench, "--case", "50x10k", "--uavs", "3", "--devices", "100", "--steps", "2", "--repeat", "1",
               "--via", "both", "--json", str(tmp_path / "a.json"), cwd=tmp_path)  # fmt: skip
    run_script(str(ROOT / "benchmarks/plot_scaling.py"), str(tmp_path / "a.json"), "--out", str(tmp_path / "c.png"),
               cwd=tmp_path)  # fmt: skip
    assert (tmp_path / "c.png").stat().st_size > 10_000
    proc = run_script(str(ROOT / "benchmarks/bench_states.py"), "--uavs", "6", "--episodes", "1", "--steps", "4",
                      cwd=tmp_path)  # fmt: skip
    assert proc.stdout.count("| all |") == 2 and proc.stdout.count("| locality |") == 2, proc.stdout
    proc = run_script(str(ROOT / "benchmarks/bench_learning_run.py"), "--uavs", "4", "--devices", "200",
                      "--episodes", "2", "--steps", "3", cwd=tmp_path)  # fmt: skip
    assert "| 1 | 12 |" in proc.stdout, proc.stdout  # episode 1: 4 agents x 3 steps
    proc = run_script(str(ROOT / "benchmarks/bench_runs.py"), "--methods", "dqlsi", "--scenarios", "paper/static",
                      "--seeds", "1", "--episodes", "1", "--baseline-tree", str(ROOT), cwd=tmp_path)  # fmt: skip
    assert "| dqlsi | paper/static |" in proc.stdout and "all: " in proc.stdout, proc.stdout
    proc = run_script(str(ROOT / "benchmarks/bench_runs.py"), "--methods", "dqlsi", "--scenarios", "paper/static",
                      "--seeds", "1", "--episodes", "1", "--worker", cwd=tmp_path)  # fmt: skip
    assert "| dqlsi | paper/static |" in proc.stdout, proc.stdout
    proc = run_script(str(ROOT / "benchmarks/profile_run.py"), "paper/static", "--no-py-spy", "--set",
                      "learning.episodes=2", "--set", "learning.eval_episodes=1", cwd=tmp_path)  # fmt: skip
    share = {cells[1].strip(): cells[2].strip() for cells in (r.split("|") for r in proc.stdout.splitlines())
             if len(cells) > 3 and cells[2].strip().endswith("%")}  # fmt: skip
    share = {k: float(v.rstrip(" %")) for k, v in share.items()}
    # Inclusive times nest: the episodes hold the agents' steps, which hold the association.
    episodes, steps = share["whole episodes (run_episode)"], share["agents' steps (UAV._life)"]
    assert 100.0 >= episodes > steps > share["association (World.association)"] > 0.0, proc.stdout
    proc = run_script(str(ROOT / "benchmarks/bench_batching.py"), "--uavs", "4", "16", "--repeat", "1", cwd=tmp_path)
    assert proc.stdout.count("| flight |") == 2 and proc.stdout.count("| local total |") == 2, proc.stdout
    gif = tmp_path / "a.gif"
    run_script(str(ROOT / "benchmarks/bench_animate.py"), "--frames", "20", "--out", str(gif), cwd=tmp_path)
    assert gif.stat().st_size > 1000


def test_bench_runs_times_an_old_tree_with_its_own_baselines_actors(tmp_path: Path, monkeypatch):
    # --baseline-tree at a commit before actors/baselines/ (e.g. 53aa69e, issue 24's baseline):
    # the child imported actors.baselines, found this checkout's package and failed in it.
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    spec = importlib.util.spec_from_file_location("bench_runs", ROOT / "benchmarks/bench_runs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    old, new = tmp_path / "old", tmp_path / "new"
    old.mkdir()
    (old / "controller.py").write_text("")
    (new / "baselines").mkdir(parents=True)
    assert mod.baseline_actors(old) == ["actors.controller"]
    assert mod.baseline_actors(new) == ["actors.baselines"]
    assert mod.baseline_actors(ROOT / "actors") == ["actors.baselines"]


def test_the_extension_examples_run_as_scripts(tmp_path: Path):
    # docs/EXTENDING.md's worked examples: importing the file registers the extension, and the
    # script compares it with the built-in on a tiny run (their models: test_mobility, test_reward).
    tiny = ["--episodes", "1", "--eval-episodes", "1", "--set", "learning.max_steps=15"]
    proc = run_script(str(ROOT / "scenarios/examples/gauss_markov.py"), *tiny, cwd=tmp_path)
    rows = [line.split() for line in proc.stdout.splitlines()[1:]]
    assert [r[0] for r in rows] == ["random_walk", "gauss_markov"]
    assert all(0.0 <= float(r[1]) <= 1.0 and 0.0 < float(r[2]) <= 1.0 for r in rows), proc.stdout
    proc = run_script(str(ROOT / "scenarios/examples/altitude_reward.py"), *tiny, cwd=tmp_path)
    rows = [line.split() for line in proc.stdout.splitlines()[1:]]
    assert [r[0] for r in rows] == ["dqlsi", "altitude_penalty"]
    assert all(0.0 <= float(r[1]) <= 1.0 and 200.0 <= float(r[3]) <= 400.0 for r in rows), proc.stdout
    bad = subprocess.run([sys.executable, str(ROOT / "scenarios/examples/gauss_markov.py"), "--set",
                          "devices.gm_alpha=2"], capture_output=True, text=True, cwd=tmp_path)  # fmt: skip
    assert bad.returncode == 2 and bad.stderr.strip().startswith("error: --set: devices.gm_alpha: must be")
    assert len(bad.stderr.strip().splitlines()) == 1


def test_extending_md_shows_the_worked_examples_as_they_are():
    # Each class in docs/EXTENDING.md is the example's file, verbatim (the mobility model's is now
    # shipped, uavbs_des/models/gauss_markov.py, as it was written); its TOML blocks parse, and
    # the scenario block is a valid scenario.
    text = (ROOT / "docs" / "EXTENDING.md").read_text()
    blocks = re.findall(r"```(python|toml)\n(.*?)```", text, flags=re.S)
    classes = [code for lang, code in blocks if lang == "python" and code.startswith("@register_")]
    files = {
        "gauss_markov": ROOT / "uavbs_des/models/gauss_markov.py",
        "altitude_reward": ROOT / "scenarios/examples/altitude_reward.py",
    }
    examples = {name: files[name].read_text() for name in EXAMPLES}
    assert len(classes) == 2 and all(code in examples[name] for code, name in zip(classes, EXAMPLES, strict=True))
    tables = [tomllib.loads(code) for lang, code in blocks if lang == "toml"]
    assert [t["project"]["entry-points"] for t in tables if "project" in t][0]
    (scenario,) = [t for t in tables if "devices" in t]
    assert from_mapping(scenario)["devices.gm_alpha"] == 0.9
