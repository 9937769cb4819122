"""CPU time of whole runs, as the reproduction makes them, beside another tree's.

    python benchmarks/bench_runs.py [--methods dqlsi,cql,...] [--scenarios paper/static,...]
                                    [--seeds 1,2] [--episodes E] [--baseline-tree DIR] [--worker]

Each run (``uavbs-des run SCENARIO --set method=M --seed S``: the scenario's learning and
evaluation episodes, outputs written to a scratch folder) goes in a fresh Python process whose
imports (scikit-learn included) are not timed, so a row is what one task of
``uavbs-des reproduce`` costs a worker that has already started. With ``--baseline-tree`` the
same runs are made from that checkout too (e.g. ``git archive b27996c | tar -x -C DIR``), the
two trees interleaved run by run, so the machine's load hits both alike. ``--worker`` times a
run as a worker of ``uavbs-des sweep`` or ``reproduce`` makes it: with the compiled kernel
(the ``fast`` extra) loaded before the clock starts, as a worker loads it once for all its runs. The table gives the
mean CPU seconds per run over the seeds and the ratio baseline / this tree; no test asserts a
timing.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import tempfile
import time
from pathlib import Path

from bench_decisions import in_fresh_process

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_METHODS = "dqlsi,cql,cql_centroid,es"
DEFAULT_SCENARIOS = "paper/dynamic_even_rw,paper/dynamic_uneven_rwp"
#: The methods that import scikit-learn (CQL's k-means). Importing it in a DQLSI run would hide
#: what a user's run pays: scikit-learn's own large allocations raise malloc's mmap threshold,
#: and with it gone the association's (M, N) temporaries of 16 UAVs were mapped and unmapped
#: every call (380k page faults, 0.8 s of system time a run, until 8615bdb reused them).
KMEANS_METHODS = frozenset({"cql", "cql_centroid"})


def baseline_actors(actors_dir: Path) -> list[str]:
    """The modules of the baselines' actors in the tree whose ``actors/`` is ``actors_dir``:
    ``actors.baselines`` (a package since 6d7362e) or ``actors.controller`` (before). Looked up
    as files, so that a name the timed tree lacks is never imported from another checkout."""
    return [m for m, path in (("actors.baselines", "baselines"), ("actors.controller", "controller.py"))
            if (actors_dir / path).exists()]  # fmt: skip


def child(spec: dict) -> dict:
    """One run in this process (its tree first on sys.path); CPU s past the imports."""
    import importlib

    import actors.world  # noqa: F401  (imports are not timed)
    import uavbs_des.models.baselines  # noqa: F401
    from uavbs_des.cli import main

    for module in baseline_actors(Path(actors.world.__file__).parent):
        importlib.import_module(module)
    if spec.get("worker"):  # as a sweep's or the reproduction's worker: the kernel loaded once, untimed
        from uavbs_des.models import kernels

        if hasattr(kernels, "preload"):
            kernels.preload()

    if spec["method"] in KMEANS_METHODS:  # only for them: its import changes how malloc maps memory
        with contextlib.suppress(ImportError):  # without the baselines extra only DQLSI-like methods run
            import sklearn.cluster  # noqa: F401  (CQL's k-means imports it on first use)
    argv = ["run", spec["scenario"], "--set", f"method={spec['method']}", "--seed", str(spec["seed"])]
    if spec["episodes"] is not None:
        argv += ["--episodes", str(spec["episodes"])]
    argv += ["--out", spec["out"], "--overwrite", "--quiet"]
    cpu = time.process_time()
    status = main(argv)
    return {"cpu_s": time.process_time() - cpu, "status": status}


def run_child(tree: Path, spec: dict) -> float:
    out = in_fresh_process(__file__, tree, spec, f"run {spec}")
    if out["status"]:
        raise SystemExit(f"error: the run {spec} from {tree} exited with status {out['status']}")
    return out["cpu_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", default=DEFAULT_METHODS, help="comma-separated methods (method = ...)")
    ap.add_argument("--scenarios", default=DEFAULT_SCENARIOS, help="comma-separated scenario files or shipped names")
    ap.add_argument("--seeds", default="1,2", help="comma-separated run seeds")
    ap.add_argument("--episodes", type=int, help="learning episodes (default: the scenario's)")
    ap.add_argument("--baseline-tree", type=Path, help="also make the runs from this checkout, interleaved")
    ap.add_argument("--worker", action="store_true", help="time a run as a sweep's worker makes it (kernel preloaded)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return
    trees = {"this": ROOT} | ({"baseline": args.baseline_tree.resolve()} if args.baseline_tree else {})
    seeds = [int(s) for s in args.seeds.split(",")]
    cells = [(m, s) for m in args.methods.split(",") for s in args.scenarios.split(",")]
    cpu: dict[tuple[str, str, str], list[float]] = {}
    with tempfile.TemporaryDirectory(prefix="bench_runs-") as scratch:
        for method, scenario in cells:
            for seed in seeds:
                for name, tree in trees.items():
                    spec = {"method": method, "scenario": scenario, "seed": seed, "episodes": args.episodes,
                            "worker": args.worker}  # fmt: skip
                    spec["out"] = str(Path(scratch) / name)
                    cpu.setdefault((method, scenario, name), []).append(run_child(tree, spec))
    print(
        f"CPU s per run, mean over seeds {seeds}, imports excluded"
        + (f"; baseline {args.baseline_tree}" * bool(args.baseline_tree))
    )
    head = "| method | scenario | this tree |" + (" baseline | baseline / this |" if len(trees) > 1 else "")
    print(head)
    print("|---|---|---:|" + ("---:|---:|" if len(trees) > 1 else ""))
    totals = dict.fromkeys(trees, 0.0)
    for method, scenario in cells:
        means = {name: sum(cpu[(method, scenario, name)]) / len(seeds) for name in trees}
        for name in trees:
            totals[name] += means[name]
        row = f"| {method} | {scenario} | {means['this']:.2f} |"
        if len(trees) > 1:
            row += f" {means['baseline']:.2f} | {means['baseline'] / means['this']:.2f} |"
        print(row)
    if len(trees) > 1:
        print(
            f"all: {totals['this']:.2f} vs {totals['baseline']:.2f} CPU s, {totals['baseline'] / totals['this']:.2f} x"
        )


if __name__ == "__main__":
    main()
