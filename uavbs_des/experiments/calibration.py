"""Calibration of gamma_th: ES's connected fraction in the static setting for each threshold.

``uavbs-des reproduce --calibrate DB,DB,... --out DIR`` writes ``DIR/calibration.csv`` (one row
per threshold and run, :data:`CALIBRATION_COLUMNS`) and ``DIR/calibration.md``; the runs go on
the sweep engine like a reproduction's (:func:`uavbs_des.experiments.reproduce_tasks.execute`), so a
calibration killed midway resumes too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from uavbs_des.experiments.reproduce_report import mean_sd
from uavbs_des.experiments.reproduce_tasks import Task, execute, run_seeds, scenario_dir
from uavbs_des.io.results import csv_text, write_atomic
from uavbs_des.models.statistics import t_quantile

CALIBRATION_COLUMNS = ("sinr_threshold_db", "run", "seed", "connected_fraction", "connected_steady", "es_best_fraction")


def calibrate(
    thresholds_db: Sequence[float],
    runs: int = 20,
    master_seed: int = 0,
    episodes: int = 15,
    workers: int | None = None,
    scenarios: Path | None = None,
    overrides: Sequence[str] = (),
    out: str | Path | None = None,
    scheduler: str | None = None,
) -> list[dict[str, Any]]:
    """ES's connected fraction in the static setting for each gamma_th (dB).

    ES's sweep of the static setting is the same in every learning episode, and it ends within
    ``episodes`` learning episodes (checked), after which every evaluation episode holds the best
    combination; so a short run gives the evaluation of a full one.

    Args:
        thresholds_db: The gamma_th values (dB).
        runs: Runs per threshold (seeds from ``master_seed``, as a reproduction's).
        master_seed: Seed of every run's seed.
        episodes: Learning episodes per run.
        workers: Local processes (0 or 1: in this process; None: every CPU).
        scenarios: The folder of the paper scenarios (default: the shipped ones).
        overrides: ``KEY=VALUE`` overrides of every run.
        out: Where the task files go (``out/runs``); a temporary folder when None.
        scheduler: A Dask scheduler's address to run on instead of local processes.

    Returns:
        One row per (threshold, run): :data:`CALIBRATION_COLUMNS`.

    Raises:
        RuntimeError: ES's sweep did not end within ``episodes``.
    """
    folder = scenarios or scenario_dir()
    seeds = run_seeds(master_seed, runs)
    path = str(folder / "static.toml")
    todo = [
        Task("es", "static", r, seed, path, tuple(overrides), episodes=episodes, sinr_threshold_db=float(th))
        for th in thresholds_db
        for r, seed in enumerate(seeds)
    ]
    if out is None:
        import tempfile

        with tempfile.TemporaryDirectory(prefix="uavbs-calibration-") as tmp:
            results = execute(todo, tmp, workers, scheduler)
    else:
        results = execute(todo, out, workers, scheduler)
    rows = []
    for t, res in zip(todo, results, strict=True):
        extra = res["extra"]
        if extra.get("es_measured") != extra.get("es_combinations"):
            raise RuntimeError(f"ES sweep incomplete in {episodes} episodes; raise episodes")
        devices = t.scenario()["devices.static"]
        rows.append(
            {
                "sinr_threshold_db": t.sinr_threshold_db,
                "run": t.run,
                "seed": t.seed,
                "connected_fraction": res["row"]["connected_fraction"],
                "connected_steady": res["row"]["connected_steady"],
                "es_best_fraction": extra["es_best_value"] / devices,
            }
        )
    return rows


def calibration_markdown(rows: list[dict[str, Any]]) -> str:
    """gamma_th vs ES's mean connected fractions (with 95 % CIs)."""
    by: dict[float, list[dict]] = {}
    for r in rows:
        by.setdefault(r["sinr_threshold_db"], []).append(r)
    lines = [
        "| gamma_th dB | runs | ES connected % (eval, time mean) | ES steady % | ES best combination % |",
        "|---|---|---|---|---|",
    ]
    for th in sorted(by):
        rs = by[th]
        cells = []
        for k in ("connected_fraction", "connected_steady", "es_best_fraction"):
            m, sd = mean_sd([100 * r[k] for r in rs])
            h = t_quantile(0.975, len(rs) - 1) * sd / math.sqrt(len(rs)) if len(rs) > 1 else math.nan
            cells.append(f"{m:.1f} ± {h:.1f}")
        lines.append(f"| {th:g} | {len(rs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_calibration(out: str | Path, rows: list[dict[str, Any]]) -> list[Path]:
    """``calibration.csv`` and ``calibration.md`` in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "calibration.csv", csv_text(CALIBRATION_COLUMNS, rows))
    write_atomic(out / "calibration.md", calibration_markdown(rows))
    return [out / "calibration.csv", out / "calibration.md"]
