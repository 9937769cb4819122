"""The settings where the start is not the answer (issue 36 item 4): scale/n16_hotspots,
n64_hotspots and n16_urban_line are the urban scale scenarios with one thing changed, and run."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import needs
from test_cli import cli, read_csv

from uavbs_des.models.config import load_scenario
from uavbs_des.models.initial_layout import initial_devices, start_positions

SCALE = Path(__file__).resolve().parents[2] / "scenarios" / "scale"


def _script():
    spec = importlib.util.spec_from_file_location("urban_references", SCALE / "urban_references.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("urban_references", mod)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize(
    ("name", "base", "changed"),
    [
        ("n16_hotspots", "n16_urban", {"devices.placement"}),
        ("n64_hotspots", "n64_urban", {"devices.placement"}),
        ("n16_urban_line", "n16_urban", {"uavs.start"}),
    ],
)
def test_each_setting_is_its_urban_scenario_with_one_thing_changed(name: str, base: str, changed: set[str]):
    a, b = load_scenario(SCALE / f"{base}.toml"), load_scenario(SCALE / f"{name}.toml")
    differ = {k for k in a.values if a[k] != b[k]}
    # (devices.clusters and cluster_sigma_m are at their defaults, 4 and 100 m, in the base too:
    # only the clusters placement reads them)
    assert differ == {"name"} | changed
    assert b["channel.model"] == "al_hourani" and b["channel.channels"] == 4
    if "hotspots" in name:
        assert b["devices.placement"] == "clusters" and b["devices.clusters"] == 4
        assert b["devices.cluster_sigma_m"] == 100.0 and b["uavs.start"] == "grid"
    else:
        assert b["uavs.start"] == "line"
    # Every value has its reason: a comment on its line or in the lines just above it.
    lines = (SCALE / f"{name}.toml").read_text().splitlines()
    for i, line in enumerate(lines):
        if "=" in line and not line.lstrip().startswith("#"):
            assert "#" in line or any(x.lstrip().startswith("#") for x in lines[max(0, i - 4) : i]), line


def test_the_hot_spots_leave_room_that_the_grid_start_does_not_take():
    # 16 UAVs, seed 200: the devices crowd into four spots, and the grid start serves under
    # half of them with the urban channel, while its interference-free ceiling is every device.
    from uavbs_des.models import reference as R

    p = load_scenario(SCALE / "n16_hotspots.toml", ["seed=200"]).params
    xy = np.vstack(initial_devices(p, 200))
    grid = start_positions(p, 200)
    radio = p.radio_for(200).of_uavs(range(len(grid)))
    assert R.served(xy, grid, radio) / len(xy) < 0.5
    assert R.noise_limited_fraction(xy, grid, radio) > 0.99


@pytest.mark.parametrize("name", ["n16_hotspots", "n16_urban_line"])
def test_the_setting_runs_through_the_cli(name: str, tmp_path: Path):
    out = tmp_path / name
    proc = cli("run", f"scale/{name}", "--episodes", "1", "--set", "learning.eval_episodes=1", "--set",
               "learning.max_steps=3", "--out", str(out), "--quiet")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = read_csv(out / "overall.csv")
    assert [r["phase"] for r in rows] == ["learn", "eval"]
    assert 0.0 < float(read_csv(out / "samples.csv")[0]["connected_fraction"]) < 1.0


def test_the_learners_table_pairs_by_seed_and_closes_the_gap_by_hand(capsys):
    needs("scipy")
    mod = _script()
    refs = {
        s: {"start": a, "grid": a, "kmeans": 0.5, "mozaffari": 0.6, "hill_climb": h, "ceiling": 1.0}
        for s, a, h in ((1, 0.4, 0.9), (2, 0.5, 0.7))
    }
    run = {"time_s": 30.0, "curve": []}
    got = {
        "dqlsi": {1: {**run, "placed": 0.65, "start": 0.4, "energy_kj": 100.0},
                  2: {**run, "placed": 0.6, "start": 0.5, "energy_kj": 60.0}},
        "is_mozaffari": {1: {**run, "placed": 0.65, "start": 0.4, "energy_kj": 50.0},
                         2: {**run, "placed": 0.5, "start": 0.5, "energy_kj": 40.0}},
    }  # fmt: skip
    mod.print_learn_table("x", [1, 2], got, refs)
    out = capsys.readouterr().out
    row = next(r for r in out.splitlines() if r.startswith("| dqlsi |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    # placed (65 + 60) / 2; gain (+25, +10) -> +17.5; gap closed (25 + 10) / (50 + 20), by seed 50 and 50 %;
    # of IS (100 %, 120 %) -> 110 %; energy 80 kJ; energy / IS's (2, 1.5) -> 1.75 x
    assert cells[1] == "2" and cells[2].startswith("62.5 ± ") and cells[3] == "--" and cells[4].startswith("+17.5 ± ")
    assert cells[5] == "50 % (50 to 50)" and cells[6].startswith("110 ± ")
    assert cells[7].startswith("80 ± ") and cells[8].startswith("1.75 ± ")
    # IS (Mozaffari) against DQLSI, paired: (65 - 65, 50 - 60) -> -5 points
    other = next(r for r in out.splitlines() if r.startswith("| is_mozaffari |"))
    assert [c.strip() for c in other.strip("|").split("|")][3].startswith("-5.0 ± ")
    assert math.isnan(mod._ci([math.nan])[0])
