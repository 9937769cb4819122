"""Where a run's time goes: one ``uavbs-des run`` profiled by cProfile and, beside it, by
sampling (py-spy, if it is on the PATH), as shares of the run in the same buckets.

    python benchmarks/profile_run.py [SCENARIO] [--seed S] [--worker] [--set KEY=VALUE ...]
                                     [--py-spy | --no-py-spy]

A bucket is the time inside a function of the simulator and everything it calls (inclusive),
so buckets may nest (the association is inside the agents' steps). cProfile charges every
Python call a fixed cost, which inflates the parts made of many small calls (the agents' steps)
against those made of few large numpy calls (the association); the sampler does not, so the
two columns side by side show how much of a share is the profiler's own. ``--worker`` loads the
compiled association kernel first, as a worker of ``uavbs-des sweep`` or ``reproduce`` does.
No test asserts a timing.
"""

from __future__ import annotations

import argparse
import collections
import cProfile
import pstats
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

#: (bucket, the functions whose inclusive time it is: (file suffix, function name)).
BUCKETS: list[tuple[str, tuple[tuple[str, str], ...]]] = [
    ("whole episodes (run_episode)", (("uavbs_des/run.py", "run_episode"),)),
    ("episode set-up (World.__init__)", (("actors/world.py", "__init__"),)),
    ("agents' steps (UAV._life)", (("actors/uav.py", "_life"),)),
    ("association (World.association)", (("actors/world.py", "association"),)),
    ("  of it: device positions", (("actors/devices.py", "positions"),)),
    ("flight and battery (UAV._fly)", (("actors/uav.py", "_fly"),)),
    ("observation (UAV.observe)", (("actors/uav.py", "observe"),)),
    ("broadcast (channel.broadcast)", (("actors/broadcast.py", "broadcast"),)),
    ("learning (policy.learn)", (("uavbs_des/models/qlearning.py", "learn"),)),
    ("acting (policy.act)", (("uavbs_des/models/qlearning.py", "act"),)),
    ("reward (Eq. 8)", (("uavbs_des/models/reward.py", "__call__"),)),
    ("device legs (mobility)", (("actors/devices.py", "next_leg"),)),
    ("network samples (Monitor.sample)", (("actors/monitor.py", "sample"),)),
]


def _argv(args: argparse.Namespace, out: str) -> list[str]:
    argv = ["run", args.scenario, "--seed", str(args.seed), "--out", out, "--overwrite", "--quiet"]
    for kv in args.set:
        argv += ["--set", kv]
    return argv


def cprofile_shares(args: argparse.Namespace) -> dict[str, float]:
    """Bucket -> share of the run's time under cProfile (inclusive, imports excluded)."""
    import actors.world  # noqa: F401  (imports are not profiled)
    import uavbs_des.models.baselines  # noqa: F401
    from uavbs_des.cli import main

    if args.worker:
        from uavbs_des.models import kernels

        kernels.preload()
    with tempfile.TemporaryDirectory() as out:
        prof = cProfile.Profile()
        prof.runcall(main, _argv(args, out))
    stats = pstats.Stats(prof).stats  # (file, line, name) -> (cc, nc, tt, ct, callers)
    total = max(ct for (_, _, name), (_, _, _, ct, _) in stats.items() if name == "main")
    shares = {}
    for bucket, funcs in BUCKETS:
        ct = sum(v[3] for (f, _, name), v in stats.items() for suf, fn in funcs if f.endswith(suf) and name == fn)
        shares[bucket] = ct / total
    return shares


def sampled_shares(args: argparse.Namespace) -> dict[str, float] | None:
    """Bucket -> share of the samples of a py-spy record of the same run, or None without py-spy."""
    spy = shutil.which("py-spy")
    if spy is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "raw.txt"
        code = "import sys\n"
        if args.worker:
            code += "from uavbs_des.models import kernels; kernels.preload()\n"
        code += "from uavbs_des.cli import main; sys.exit(main(sys.argv[1:]))"
        cmd = [spy, "record", "-r", "250", "-f", "raw", "-o", str(raw), "--", sys.executable, "-c", code]
        subprocess.run(cmd + _argv(args, str(Path(tmp) / "out")), check=True, capture_output=True)
        counts: collections.Counter[str] = collections.Counter()
        total = 0
        for line in raw.read_text().splitlines():
            stack, _, n = line.rpartition(" ")
            frames = stack.split(";")
            if not any("cmd_run" in f for f in frames):  # imports and start-up: not the run
                continue
            total += int(n)
            for bucket, funcs in BUCKETS:
                if any(_frame_is(f, suf, fn) for f in frames for suf, fn in funcs):
                    counts[bucket] += int(n)
    return {b: counts[b] / max(total, 1) for b, _ in BUCKETS}


def _frame_is(frame: str, suffix: str, name: str) -> bool:
    # py-spy's raw frames read "Class.method (path/file.py:line)" or "function (path/file.py:line)"
    m = re.match(r"(?:[\w<>.]*\.)?([\w<>]+) \((.*?)(?::\d+)?\)$", frame)
    return m is not None and m.group(1) == name and m.group(2).endswith(suffix)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="paper/dynamic_even_rw")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--worker", action="store_true", help="load the compiled kernel first, as a sweep's worker")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--py-spy", action=argparse.BooleanOptionalAction, default=True, help="also sample (py-spy)")
    args = ap.parse_args()
    prof = cprofile_shares(args)
    spy = sampled_shares(args) if args.py_spy else None
    print(f"{args.scenario}, seed {args.seed}" + (", worker (kernel loaded)" * args.worker) + ": share of the run")
    print("| part | cProfile | sampling (py-spy) |")
    print("|---|---:|---:|")
    for bucket, _ in BUCKETS:
        s = "-" if spy is None else f"{100 * spy[bucket]:.1f} %"
        print(f"| {bucket} | {100 * prof[bucket]:.1f} % | {s} |")


if __name__ == "__main__":
    main()
