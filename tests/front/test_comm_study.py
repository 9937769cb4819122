"""The communication study (scenarios/studies/comm_study.py): its statistics against numbers
worked out by hand, its answers' rules on built cells, and its --quick run end to end on a tiny
size (1 learning and 1 evaluation episode of at most 15 decisions), so it cannot rot."""

from __future__ import annotations

import csv
import importlib.util
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import requires

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scenarios/studies/comm_study.py"
TINY = ["--set", "learning.episodes=1", "--set", "learning.eval_episodes=1", "--set", "learning.max_steps=15"]


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location("comm_study", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclasses look their module up
    spec.loader.exec_module(mod)
    yield mod
    sys.modules.pop(spec.name, None)


@requires("scipy")  # Student's t
def test_paired_difference_interval_and_minimum_detectable_effect(study):
    # d = b - a = [1, 0, 2, 1]: mean 1, sd sqrt(2/3); t_{0.975,3} = 3.182446, t_{0.80,3} = 0.978472.
    a = {"seed": np.array([0.0, 1, 2, 3]), "x": np.array([1.0, 2, 3, 4])}
    b = {"seed": np.array([3.0, 2, 1, 0]), "x": np.array([5.0, 5, 2, 2])}  # paired by seed, not by position
    d = study.paired(a, b, "x")
    sd = math.sqrt(2 / 3)
    assert (d.n, d.mean) == (4, pytest.approx(1.0)) and d.sd == pytest.approx(sd)
    assert d.half == pytest.approx(3.182446 * sd / 2, rel=1e-5)
    assert d.mde() == pytest.approx((3.182446 + 0.978472) * sd / 2, rel=1e-5)
    assert not d.resolved  # 1 < 1.299
    # A seed where either value is NaN (a run that never placed) leaves the pair out.
    b["x"][0] = math.nan  # seed 3
    assert study.paired(a, b, "x").n == 3
    assert study.t_interval(np.array([2.0, math.nan]))[::2] == (2.0, 1)


def cell(study, kind, name, label, connected, bits, bits_axis=False):
    c = study.Cell("paper", kind, name, label, {}, bits_axis)
    n = len(connected)
    c.data = {"seed": np.arange(n, dtype=float), study.CON: np.array(connected)}
    c.data["bits_per_agent_step"] = np.full(n, bits)
    return c


@requires("scipy")
def test_the_fewest_bits_within_one_point_must_be_shown_by_the_interval(study):
    g = [0.90, 0.92, 0.88, 0.91, 0.89, 0.90]
    genie = cell(study, "reference", "genie", "genie", g, 96.0)
    none = cell(study, "reference", "none", "none", [x - 0.05 for x in g], 96.0)
    # every_k 2: exactly the genie's fractions less 0.002, shown within 1 point; every_k 8: its mean
    # is within 1 point, but one seed far below makes its interval too wide to show it.
    k2 = cell(study, "series", "every_k", "2", [x - 0.002 for x in g], 48.0, True)
    k8 = cell(study, "series", "every_k", "8", [x + 0.01 for x in g[:-1]] + [g[-1] - 0.08], 12.0, True)
    text = study.fewest_bits([genie, none, k2, k8])
    assert text.startswith("**48.0** bits (every_k 2; -0.002 +- 0.000") and study.bits(none) == 0.0
    text = study.fewest_bits([genie, none, k8])
    assert text.startswith("none shown: fewest with the mean within 1 point 12.0 bits (every_k 8")
    # The seeds that would show it: ((1.96 + 0.84) sd / (mean + 0.01))^2, worked by hand below.
    d = study.paired(genie.data, k8.data, study.CON)
    need = math.ceil(((1.959964 + 0.841621) * d.sd / (d.mean + 0.01)) ** 2)
    assert f"about {need} seeds would show it" in text and need > len(g)
    # No communication within 1 point of the genie: 0 bits are enough.
    none0 = cell(study, "reference", "none", "none", [x + 0.001 for x in g], 96.0)
    assert study.fewest_bits([genie, none0, k2]).startswith("**0.0** bits (no communication")


def test_every_point_of_the_study_validates_or_waits_for_its_issue(study):
    p = study.plan()
    assert set(p.cells) >= {"paper", "hotspots", "uneven_loads", "random_waypoint", "gauss_markov", "out_of_step"}
    for key, cells in p.cells.items():
        names = [c.name for c in cells]
        assert names[:2] == ["genie", "none"], key  # the references at every setting
        assert ("ES" in names) == study.setting_of(key).baselines
    # Every series runs somewhere; a setting that names its series (or points) runs those and no other.
    for s in study.SERIES:
        assert any(c.name == s.name for cells in p.cells.values() for c in cells), s.name
    assert {c.name for c in p.cells["hotspots"] if c.kind == "series"} == {"every_k"}
    assert len([c for c in p.cells["hotspots"] if c.kind == "series"]) == 4
    assert [(c.name, c.label) for c in p.cells["n64"] if c.kind == "series"] == [("shared medium", "802.15.4 CSMA")]


def test_the_quick_run_is_the_full_studys_cells_less_the_scale_series(study):
    full, quick = study.plan(), study.plan(quick=True)
    assert set(quick.cells) == set(full.cells) - {"n64"}
    assert [c.name for c in quick.cells["n16"]] == ["genie", "none"]
    for key in set(quick.cells) - {"n16"}:
        assert [c.overrides for c in quick.cells[key]] == [c.overrides for c in full.cells[key]], key


def test_a_sweep_file_names_its_scenario_relative_to_itself_so_a_moved_tree_resumes(tmp_path: Path, study, monkeypatch):
    # A copy of the scenarios with a runs folder beside them; the sweep file is written there,
    # then the whole tree moves: the sweep reads the moved tree's scenario, with the same points.
    shutil.copytree(ROOT / "scenarios", tmp_path / "a" / "scenarios")
    # The study's definition (comm_plan.py, the script's sibling) names the scenarios from HERE.
    monkeypatch.setattr(sys.modules["comm_plan"], "HERE", tmp_path / "a" / "scenarios" / "studies")
    setting, cells = study.setting_of("paper"), study.plan(quick=True).cells["paper"][:2]
    runs = tmp_path / "a" / "runs" / "paper"
    runs.mkdir(parents=True)
    (runs / "sweep.toml").write_text(study.sweep_text(setting, cells, 2, {}, True, runs))
    before = study.load_sweep(runs / "sweep.toml")
    (tmp_path / "a").rename(tmp_path / "b")
    after = study.load_sweep(tmp_path / "b" / "runs" / "paper" / "sweep.toml")
    assert [p.id for p in after.points] == [p.id for p in before.points] and len(after.points) == 2
    assert Path(after.base.source).resolve().is_relative_to(tmp_path / "b"), after.base.source


@requires("scipy")
def test_the_confirmation_reads_fresh_seeds_against_the_study_and_pools_both(study):
    """A study effect is confirmed only if the fresh seeds resolve it with the same sign; the
    pooled column pairs all seeds; within 1 point is read on the pool."""
    plan = study.confirm_plan()
    assert set(plan.cells) == set(study.CONFIRM)
    labels = {k: [f"{c.name}/{c.label}" for c in v if c.kind == "series"] for k, v in plan.cells.items()}
    assert {k: set(v) for k, v in labels.items()} == {k: set(v) for k, v in study.CONFIRM.items()}
    assert set(study.CONFIRM_SEEDS).isdisjoint(range(study.SEEDS))  # fresh: none of the study's

    def built(seeds, genie, none, point):
        cells = [c for c in study.plan({"n16"}).cells["n16"] if c.kind == "reference" or c.label == "8"]
        cells = [c for c in cells if c.kind == "reference" or c.name == "quantised"]
        for c, con in zip(cells, (genie, none, point), strict=True):
            c.data = {"seed": np.array(seeds, dtype=float), study.CON: np.array(con), study.TIM: np.zeros(len(seeds))}
        return study.Plan({"n16": cells})

    g = [0.56, 0.55, 0.57, 0.56]
    # The study: genie - none = +2 points on every seed (resolved); the fresh seeds: +2 again, or
    # the sign flipped. quantised 8 - genie: -0.4, 0, -0.3, +0.1 points (mean -0.15, half-width
    # 0.39: not resolved); pooled over 8 seeds, half-width 0.18: the lower end -0.33 > -1 point.
    q = [x + d for x, d in zip(g, (-0.004, 0.0, -0.003, 0.001), strict=True)]
    st = built([0, 1, 2, 3], g, [x - 0.02 for x in g], q)
    same = built([16, 17, 18, 19], g, [x - 0.02 for x in g], q)
    flip = built([16, 17, 18, 19], g, [x + 0.02 for x in g], q)
    yes, no = study.confirm_table(st, same), study.confirm_table(st, flip)
    row = next(x for x in yes.splitlines() if "genie - none | connected" in x)
    assert "| +2.0 +- 0.0 pt | +2.0 +- 0.0 pt | **yes** | +2.0 +- 0.0 pt |" in row
    assert "| no |" in next(x for x in no.splitlines() if "genie - none | connected" in x)
    q8 = next(x for x in yes.splitlines() if "quantised 8 - genie | connected" in x)
    assert "| (not resolved in the study) | -0.2 +- 0.2 pt | **shown** |" in q8
    # The same point 2 points below the genie on every seed is not within 1 point.
    low = built([16, 17, 18, 19], g, [x - 0.02 for x in g], [x - 0.02 for x in g])
    far = study.confirm_table(built([0, 1, 2, 3], g, [x - 0.02 for x in g], [x - 0.02 for x in g]), low)
    assert next(x for x in far.splitlines() if "quantised 8 - genie | connected" in x).endswith("| not shown |")


def test_a_point_that_does_not_validate_is_an_error_of_the_study(study, monkeypatch):
    bad = study.Series("bad", ({"broadcast.policy": "nowhere"},), "broadcast.policy")
    monkeypatch.setattr(sys.modules["comm_plan"], "SERIES", (*study.SERIES, bad))  # the definition, comm_plan.py
    with pytest.raises(study.ScenarioError, match="series bad"):
        study.plan({"paper"})


@pytest.mark.slow  # whole scripts end to end: .ci/run runs them (python -m pytest -m slow)
def test_quick_study_end_to_end_on_a_tiny_size(tmp_path: Path, study):
    out, figs = tmp_path / "out", tmp_path / "figs"
    doc = tmp_path / "STUDY.md"
    begin = "<!-- quick:begin (written by scenarios/studies/comm_study.py) -->"
    doc.write_text(f"top\n{begin}\nold\n<!-- quick:end -->\nend\n")
    args = [sys.executable, str(SCRIPT), "--quick", "--seeds", "2", "--settings", "paper,gauss_markov", "--out",
            str(out), "--figures", str(figs), "--workers", "2", "--doc", str(doc), *TINY]  # fmt: skip
    proc = subprocess.run(args, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "QUICK RUN (2 seeds)" in proc.stdout
    with open(out / "cells.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    p = study.plan({"paper", "gauss_markov"})
    assert len(rows) == sum(len(c) for c in p.cells.values()) and all(r["seeds"] == "2" for r in rows)
    # The other cells' links have no shared medium: no frame collides or is deferred (a link without
    # the counters at all would leave them empty: not applicable).
    ideal = [r for r in rows if r["name"] != "shared medium"]
    assert all(r["collided_per_frame"] in ("", "0.0") and r["deferred_per_frame"] in ("", "0.0") for r in ideal)
    every_k = [float(r["bits_per_agent_step"]) for r in rows if r["setting"] == "paper" and r["name"] == "every_k"]
    assert every_k == sorted(every_k, reverse=True) and every_k[0] < 96.0  # k = 2, 4, 8, 16
    for name in ("comm_study_pareto_connected.png", "comm_study_pareto_time.png"):
        assert (figs / name).stat().st_size > 10_000
    text = doc.read_text()
    assert text.startswith("top\n") and text.endswith("<!-- quick:end -->\nend\n") and "old" not in text
    # The doc gets the answers; the quick run's cells stay in OUT/cells.md.
    assert f"| {study.setting_of('paper').title} |" in text and "| paper | genie |" not in text
    assert "| paper | genie |" in (out / "cells.md").read_text()
    # Started again, it resumes: every run is found done and none runs twice.
    again = subprocess.run(args, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert again.returncode == 0 and again.stdout.count(" 0 finished,") == 2, again.stdout[-2000:]


def test_bad_options_are_one_line_errors(tmp_path: Path):
    for bad in (["--settings", "nowhere"], ["--set", "uavs.count=0"]):
        proc = subprocess.run([sys.executable, str(SCRIPT), "--out", str(tmp_path / "o"), *bad], capture_output=True,
                              text=True, cwd=tmp_path)  # fmt: skip
        assert proc.returncode == 2 and proc.stderr.startswith("error: "), proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()
