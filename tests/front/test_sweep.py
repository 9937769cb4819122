"""Sweeps: the sweep file, resuming, errors, the table, and the same results on every engine."""

from __future__ import annotations

import concurrent.futures as cf
import csv
import dataclasses
import json
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import needs

from uavbs_des.cli import main
from uavbs_des.experiments import sweep as sw
from uavbs_des.models.config import SCHEMA, Key, ScenarioError

ROOT = Path(__file__).resolve().parents[2]
BASE = ROOT / "scenarios" / "paper" / "dynamic_even_rw.toml"

TINY_SET = """
[set]
"learning.episodes" = 1
"learning.eval_episodes" = 1
"learning.max_steps" = {steps}
"devices.static" = 20
"devices.mobile" = 10
"metrics.sample_period_s" = 10.0
"""
GRID = """
[grid]
"broadcast.loss_probability" = [0.0, 0.5]
"broadcast.delay_s" = [0.0, 2.0]
"""


def write_sweep(folder: Path, body: str = GRID, seeds: str = "[1, 2]", steps: int = 20, top: str = "") -> Path:
    """A sweep file in ``folder`` whose base scenario is given relative to it."""
    folder.mkdir(parents=True, exist_ok=True)
    rel = os.path.relpath(BASE, folder)
    path = folder / "s.toml"
    path.write_text(f'scenario = "{rel}"\nseeds = {seeds}\n{top}{TINY_SET.format(steps=steps)}{body}')
    return path


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _default_sigint() -> None:
    # A shell that starts a job in the background (e.g. CI under nohup ... &) leaves SIGINT
    # ignored, and Python then installs no KeyboardInterrupt handler: the Ctrl-C tests need it.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def cli(*args: str, **kw) -> subprocess.Popen:
    exe = shutil.which("uavbs-des")
    cmd = [exe] if exe else [sys.executable, "-m", "uavbs_des"]
    kw.setdefault("preexec_fn", _default_sigint)
    return subprocess.Popen([*cmd, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def snapshot(out: Path) -> dict[str, bytes]:
    """Every output file of a sweep folder, by relative path."""
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


# --- the sweep file ------------------------------------------------------------------------


def test_grid_is_the_cartesian_product_in_file_order(tmp_path: Path):
    s = sw.load_sweep(write_sweep(tmp_path, seeds="3"))
    assert s.keys == ("broadcast.loss_probability", "broadcast.delay_s")
    assert [tuple(p.values.values()) for p in s.points] == [(0.0, 0.0), (0.0, 2.0), (0.5, 0.0), (0.5, 2.0)]
    assert s.seeds == (0, 1, 2)
    assert len(s.runs()) == 12 and s.runs()[:2] == [(s.points[0], 0), (s.points[0], 1)]
    assert len({p.id for p in s.points}) == 4
    for p in s.points:
        assert p.scenario["learning.max_steps"] == 20  # [set] applies to every point
        assert p.scenario["broadcast.delay_s"] == p.values["broadcast.delay_s"]


def test_explicit_points_and_stable_ids(tmp_path: Path):
    body = """points = [
  {},
  { "broadcast.loss_probability" = 0.5 },
  { broadcast = { delay_s = 2.0 } },
]
"""
    s = sw.load_sweep(write_sweep(tmp_path / "a", "", top=body))
    assert s.keys == ("broadcast.loss_probability", "broadcast.delay_s")
    # A point shows the base value of a swept key it does not state.
    assert [tuple(p.values.values()) for p in s.points] == [(0.0, 0.0), (0.5, 0.0), (0.0, 2.0)]
    # The same scenario has the same id, whichever form and order named it: runs are reused.
    g = sw.load_sweep(write_sweep(tmp_path / "b"))
    ids = {tuple(p.values.values()): p.id for p in g.points}
    assert [p.id for p in s.points] == [ids[(0.0, 0.0)], ids[(0.5, 0.0)], ids[(0.0, 2.0)]]


BAD = [
    ("not toml [", None, "not valid TOML"),
    ("{head}\nbogus = 1\n", "bogus", "unknown key"),
    ('seeds = 2\nscenario = "nowhere.toml"\n', "scenario", "no such file"),
    ("seeds = 2\n", "scenario", "missing"),
    ("{scen}\n", "seeds", "missing"),
    ("{scen}\nseeds = 0\n", "seeds", "count n >= 1"),
    ("{scen}\nseeds = [1, 1]\n", "seeds", "distinct"),
    ("{scen}\nseeds = [-1]\n", "seeds", "distinct"),
    ('{head}\n[grid]\n"broadcast.loss_probability" = 0.5\n', "grid.broadcast.loss_probability", "non-empty list"),
    ('{head}\n[grid]\n"broadcast.loss_probability" = [0.5, 1.5]\n', "grid.broadcast.loss_probability", "<= 1"),
    ('{head}\n[grid]\n"broadcast.los_probability" = [0.5]\n', "grid.broadcast.los_probability", "did you mean"),
    ('{head}\n[grid]\n"seed" = [1, 2]\n', "grid.seed", "seeds"),
    ('{head}\n[set]\n"learning.episodes" = 0\n', "set.learning.episodes", "integer >= 1"),
    ('{head}\n[grid]\n"uavs.altitude_min_m" = [500.0]\n', "grid.uavs.altitude_min_m", "must not exceed"),
    ('{head}\npoints = [{{}}, {{ "broadcast.delay_s" = 0.0 }}]\n', "points[1]", "comes twice"),
    ('{head}\npoints = [{{ "broadcast.delay_s" = -1.0 }}]\n', "points[0].broadcast.delay_s", ">= 0"),
    ('{head}\npoints = [{{}}]\n[grid]\n"broadcast.delay_s" = [1.0]\n', "points", "not both"),
    ('{head}\n[set]\n"learning.episodes" = 2\npoints = [{{}}]\n', "set.points", "before the first [table]"),
]


@pytest.mark.parametrize(("text", "key", "words"), BAD, ids=[f"bad{i}" for i in range(len(BAD))])
def test_bad_sweep_file_one_line_exit_2_nothing_written(tmp_path: Path, capsys, text: str, key: str, words: str):
    scen = f'scenario = "{os.path.relpath(BASE, tmp_path)}"'
    path = tmp_path / "bad.toml"
    path.write_text(text.format(scen=scen, head=f"{scen}\nseeds = 2"))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {path}: ")
    assert (f": {key}: " in err) if key else True
    assert words in err
    assert not out.exists()


def test_bad_options_exit_2(tmp_path: Path, capsys):
    path = write_sweep(tmp_path)
    for extra in (["--workers", "-1"], ["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]):
        assert main(["sweep", str(path), "--out", str(tmp_path / "out"), *extra]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1
    assert main(["sweep", str(tmp_path / "none.toml"), "--out", str(tmp_path / "out")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


# --- running, the table, resuming ----------------------------------------------------------


def test_sweep_writes_one_file_per_run_and_one_tidy_table(tmp_path: Path, capsys):
    path, out = write_sweep(tmp_path), tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "0"]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("sweep s: 8 runs: 8 finished, 0 skipped, 0 failed in ")
    assert line.endswith(f"-> {out / 'results.csv'}")
    s = sw.load_sweep(path)
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(f"{p.id}-seed{x}.json" for p, x in s.runs())
    rows = read_csv(out / "results.csv")
    assert list(rows[0]) == list(sw.columns(s))
    assert [(r["broadcast.loss_probability"], r["broadcast.delay_s"], r["seed"]) for r in rows] == [
        (lo, d, x) for lo in ("0.0", "0.5") for d in ("0.0", "2.0") for x in ("1", "2")
    ]
    for r in rows:
        assert r["status"] == "ok" and r["error"] == ""
        assert 0.0 <= float(r["connected_fraction"]) <= 1.0 and 0.0 <= float(r["fairness"]) <= 1.0
        assert int(r["messages_delivered"]) + int(r["messages_lost"]) == int(r["messages_sent"]) > 0
        assert int(r["bits"]) == 32 * int(r["messages_sent"])
        assert (
            float(r["bits_per_agent_step"]) <= int(r["max_bits_per_agent_step"]) <= int(r["bit_budget_per_agent_step"])
        )
        lost = int(r["messages_lost"]) > 0
        assert lost == (r["broadcast.loss_probability"] == "0.5" or r["broadcast.delay_s"] == "2.0")
        rec = json.loads((out / "runs" / f"{r['point_id']}-seed{r['seed']}.json").read_text())
        assert rec["status"] == "ok" and rec["metrics"]["connected_fraction"] == float(r["connected_fraction"])
    # The same run as a single `uavbs-des run` gives the same headline numbers.
    one = tmp_path / "one"
    assert main(["run", str(BASE), "--out", str(one), "--seed", "2", "--quiet", *overrides(s.points[3])]) == 0
    summary = json.loads((one / "summary.json").read_text())
    assert summary["connected_fraction"] == float(rows[7]["connected_fraction"])
    assert summary["messages"]["lost"] == int(rows[7]["messages_lost"])


def overrides(point: sw.Point) -> list[str]:
    return [a for o in point.scenario.overrides for a in ("--set", o)]


def test_parquet_copy_holds_the_same_table(tmp_path: Path):
    pq = needs("pyarrow.parquet")
    out = tmp_path / "out"
    sw.run_sweep(write_sweep(tmp_path), out, workers=0, progress=False)
    table = pq.read_table(out / "results.parquet").to_pylist()
    rows = read_csv(out / "results.csv")
    assert len(table) == len(rows) == 8
    for t, r in zip(table, rows, strict=True):
        assert t["seed"] == int(r["seed"]) and t["status"] == r["status"]
        assert t["connected_fraction"] == float(r["connected_fraction"])
        assert t["broadcast.delay_s"] == float(r["broadcast.delay_s"])


def test_resume_skips_finished_runs_and_redoes_missing_ones(tmp_path: Path, capsys):
    path, out = write_sweep(tmp_path), tmp_path / "out"
    first = sw.run_sweep(path, out, workers=0, progress=False)
    assert (first.finished, first.skipped, first.failed, first.complete) == (8, 0, 0, True)
    before = snapshot(out)
    files = sorted((out / "runs").iterdir())
    kept = {p: p.stat().st_mtime_ns for p in files[2:]}
    for p in files[:2]:
        p.unlink()
    again = sw.run_sweep(path, out, workers=0, progress=True)
    assert (again.finished, again.skipped, again.failed) == (2, 6, 0)
    assert {p: p.stat().st_mtime_ns for p in kept} == kept  # not rewritten
    assert snapshot(out) == before
    bar = capsys.readouterr().err
    assert "8/8" in bar  # the bar covers the whole sweep, the skipped runs included


def test_a_run_recorded_before_a_metric_existed_gathers_with_that_metric_blank(tmp_path: Path):
    # A sweep resumed after an upgrade that added metrics (issue 21's messages_collided, ...):
    # its old runs keep counting, their new columns stay empty.
    path, out = write_sweep(tmp_path), tmp_path / "out"
    sw.run_sweep(path, out, workers=0, progress=False)
    old = sorted((out / "runs").iterdir())[0]
    rec = json.loads(old.read_text())
    del rec["metrics"]["messages_collided"]
    old.write_text(json.dumps(rec))
    again = sw.run_sweep(path, out, workers=0, progress=False)
    assert (again.finished, again.skipped) == (0, 8)
    rows = read_csv(out / "results.csv")
    assert [r["messages_collided"] for r in rows].count("") == 1
    assert all(r["status"] == "ok" and r["connected_fraction"] for r in rows)


def test_a_run_that_raises_is_recorded_and_the_sweep_goes_on(tmp_path: Path, monkeypatch, capsys):
    path, out = write_sweep(tmp_path), tmp_path / "out"
    real = sw.run

    def flaky(scenario, seed):
        if seed == 2 and scenario["broadcast.delay_s"] > 0:
            raise FloatingPointError("boom at seed 2")
        return real(scenario, seed)

    monkeypatch.setattr(sw, "run", flaky)
    assert main(["sweep", str(path), "--out", str(out), "--workers", "0"]) == 1
    cap = capsys.readouterr()
    assert "6 finished, 0 skipped, 2 failed" in cap.out
    assert "failed: point 1 seed 2: FloatingPointError: boom at seed 2" in cap.err
    rows = read_csv(out / "results.csv")
    bad = [r for r in rows if r["status"] == "error"]
    assert [(r["point"], r["seed"]) for r in bad] == [("1", "2"), ("3", "2")]
    assert all(r["error"] == "FloatingPointError: boom at seed 2" and r["connected_fraction"] == "" for r in bad)
    assert sum(r["status"] == "ok" for r in rows) == 6
    rec = json.loads((out / "runs" / f"{bad[0]['point_id']}-seed2.json").read_text())
    assert rec["status"] == "error" and "Traceback" in rec["traceback"]
    # Started again, the failed runs are tried again (the cause may be fixed); the others skipped.
    monkeypatch.setattr(sw, "run", real)
    assert main(["sweep", str(path), "--out", str(out), "--workers", "0"]) == 0
    assert "2 finished, 6 skipped, 0 failed" in capsys.readouterr().out
    assert all(r["status"] == "ok" for r in read_csv(out / "results.csv"))


class LosingExecutor(cf.ThreadPoolExecutor):
    """An engine that loses the runs of seed 1 (as a dead worker would)."""

    def submit(self, fn, /, *args, **kwargs):
        if args[-1].seed == 1:  # the task is the last argument
            return super().submit(lambda: (_ for _ in ()).throw(ConnectionError("worker lost")))
        return super().submit(fn, *args, **kwargs)


def test_runs_lost_by_the_engine_are_left_for_the_next_start(tmp_path: Path):
    path, out = write_sweep(tmp_path), tmp_path / "out"
    with LosingExecutor(2) as ex:
        rep = sw.run_sweep(path, out, executor=ex, progress=False)
    assert (rep.finished, rep.failed, rep.not_run, rep.complete) == (4, 0, 4, False)
    assert "4 not run" in rep.line()
    rows = read_csv(out / "results.csv")
    assert [r["status"] for r in rows] == ["missing", "ok"] * 4
    assert len(list((out / "runs").iterdir())) == 4
    rep = sw.run_sweep(path, out, workers=0, progress=False)
    assert (rep.finished, rep.skipped, rep.complete) == (4, 4, True)


def _exit_at_seed_2(task: sw.Task) -> dict:
    if task.seed == 2:
        os._exit(3)  # the worker process dies, as on an out-of-memory kill
    return sw.execute(task)


class DyingPool(cf.ProcessPoolExecutor):
    """A process pool whose worker dies at the first run of seed 2."""

    def submit(self, fn, /, *args, **kwargs):
        return super().submit(_exit_at_seed_2, args[-1], **kwargs)  # the task is the last argument


def test_a_dead_worker_loses_no_finished_run(tmp_path: Path):
    path, out = write_sweep(tmp_path), tmp_path / "out"
    with DyingPool(2, mp_context=multiprocessing.get_context("spawn")) as ex:
        rep = sw.run_sweep(path, out, executor=ex, progress=False)
    assert rep.not_run >= 4 and rep.failed == 0 and not rep.complete
    assert rep.lost_runs and all("BrokenProcessPool" in m for _, _, m in rep.lost_runs)
    written = sorted((out / "runs").glob("*.json"))
    assert len(written) == rep.finished
    assert [r["status"] for r in read_csv(out / "results.csv")].count("missing") == rep.not_run
    again = sw.run_sweep(path, out, workers=0, progress=False)
    assert (again.skipped, again.finished, again.complete) == (len(written), 8 - len(written), True)


# --- engines -------------------------------------------------------------------------------


def test_same_results_in_process_in_two_processes_and_on_any_executor(tmp_path: Path):
    path = write_sweep(tmp_path)
    sw.run_sweep(path, tmp_path / "p0", workers=0, progress=False)
    sw.run_sweep(path, tmp_path / "p2", workers=2, progress=False)
    with cf.ThreadPoolExecutor(3) as ex:
        sw.run_sweep(path, tmp_path / "th", executor=ex, progress=False)
    ref = snapshot(tmp_path / "p0")
    assert len(ref) == 8 + 2 - (0 if "results.parquet" in ref else 1)
    assert snapshot(tmp_path / "p2") == ref
    assert snapshot(tmp_path / "th") == ref


def test_same_results_on_a_dask_local_cluster(tmp_path: Path, capsys):
    distributed = needs("distributed")
    path = write_sweep(tmp_path)
    sw.run_sweep(path, tmp_path / "local", workers=0, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        args = ["sweep", str(path), "--out", str(tmp_path / "dask"), "--scheduler", cluster.scheduler_address]
        assert main(args) == 0
    assert "8 finished" in capsys.readouterr().out
    assert snapshot(tmp_path / "dask") == snapshot(tmp_path / "local")


# --- interrupted sweeps ----------------------------------------------------------------------


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_a_killed_sweep_resumes_without_losing_or_repeating_a_run(tmp_path: Path, sig: int):
    path = write_sweep(tmp_path, seeds="10", steps=40)
    out = tmp_path / "out"
    proc = cli("sweep", str(path), "--out", str(out), "--workers", "2", start_new_session=True)
    runs = out / "runs"
    deadline = time.monotonic() + 60
    while not (runs.is_dir() and len(list(runs.glob("*.json"))) >= 4):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    os.killpg(proc.pid, sig)  # the whole process group, as Ctrl-C or an OOM kill would
    _, err = proc.communicate(timeout=60)
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and err.strip().endswith("error: interrupted")
    else:
        assert proc.returncode == -signal.SIGKILL
    done = {p: (p.stat().st_ino, p.stat().st_mtime_ns) for p in runs.glob("*.json")}
    assert 4 <= len(done) < 40, "the sweep was not interrupted part-way"
    assert not list(runs.glob(".*.tmp")) or sig == signal.SIGKILL  # a kill may leave a temp file, never a run
    rep = sw.run_sweep(path, out, workers=2, progress=False)
    assert (rep.skipped, rep.finished, rep.failed, rep.complete) == (len(done), 40 - len(done), 0, True)
    assert {p: (p.stat().st_ino, p.stat().st_mtime_ns) for p in done} == done  # not run again
    rows = read_csv(out / "results.csv")
    assert len(rows) == 40 and all(r["status"] == "ok" for r in rows)
    assert len({(r["point"], r["seed"]) for r in rows}) == 40
    assert len(list(runs.glob("*.json"))) == 40


def test_errors_name_the_sweep_file():
    with pytest.raises(ScenarioError, match="no such file"):
        sw.load_sweep(ROOT / "nowhere.toml")


def test_runs_are_reused_only_for_the_same_configuration(tmp_path: Path, monkeypatch):
    path, out = write_sweep(tmp_path), tmp_path / "out"
    assert sw.run_sweep(path, out, workers=0, progress=False).finished == 8
    # A changed value in the sweep: other points, other files.
    edited = write_sweep(tmp_path / "e", steps=21)
    assert not {p.id for p in sw.load_sweep(path).points} & {p.id for p in sw.load_sweep(edited).points}
    # A new scenario key (at its default) changes nothing: the runs are reused.
    monkeypatch.setitem(SCHEMA, "zz.new_key", Key(lambda v: v, 1.0, "", "A key added since."))
    rep = sw.run_sweep(path, out, workers=0, progress=False)
    assert (rep.skipped, rep.finished) == (8, 0)
    # A changed default that the points take up: same ids, but the runs are not reused.
    key = "broadcast.ge_p_good_to_bad"  # not set by the base scenario
    assert sw.load_sweep(path).points[0].scenario[key] == SCHEMA[key].default
    ids = [p.id for p in sw.load_sweep(path).points]
    monkeypatch.setitem(SCHEMA, key, dataclasses.replace(SCHEMA[key], default=0.2))
    again = sw.load_sweep(path)
    assert [p.id for p in again.points] == ids
    assert again.points[0].scenario[key] == 0.2
    rep = sw.run_sweep(again, out, workers=0, progress=False)
    assert (rep.skipped, rep.finished) == (0, 8)
    rec = json.loads(next((out / "runs").glob("*.json")).read_text())
    assert rec["config"][key] == 0.2
