"""``ballplate sweep``: a parameter sweep, on this machine or a Dask cluster."""

from __future__ import annotations

import json
import sys

from ..errors import InputError


def _cmd_sweep(args) -> int:
    import time
    from pathlib import Path

    from ..report.outdir import check_out_dir, staged
    from ..sweep.core import finish, run_sweep
    from ..sweep.report import write_results
    from ..sweep.spec import load_spec
    if not args.out.strip():
        raise InputError("--out: expected a folder name, got nothing")
    if args.workers is not None and not 1 <= args.workers <= 256:
        raise InputError(f"--workers: must be a whole number from 1 to 256, got {args.workers}")
    if args.executor != "dask" and (args.workers is not None or args.scheduler):
        raise InputError("--workers/--scheduler: need --executor dask")
    if args.scheduler is not None and not args.scheduler.strip():
        raise InputError("--scheduler: expected an address like tcp://host:8786, got nothing")
    spec = load_spec(args.spec)
    out = check_out_dir(args.out, "--out")
    t0 = time.perf_counter()
    table = run_sweep(spec, out, executor=args.executor, workers=args.workers or 2, scheduler=args.scheduler,
                      resume=args.resume, progress=not args.quiet)
    wall = time.perf_counter() - t0
    with staged(out, "--out") as tmp:
        s = write_results(spec, table, tmp, Path(args.out), wall_s=wall)
    finish(out)
    if args.json:
        from ..report.figures import json_safe
        json.dump(json_safe(s), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        from ..sweep.report import summary_text
        sys.stdout.write(summary_text(s))
        hist = "tracking.png" if s.get("tracking_rms_mm") is not None else "settling_time.png"
        print(f"  wrote {args.out}/runs.parquet, summary.json, summary.txt, success_rate.png, {hist}, "
              "worst_runs.png, worst_*.toml")
    return 0


def register(sub) -> None:
    sp = sub.add_parser("sweep", help="Monte-Carlo / grid sweep of parameters and gains (runs.parquet, plots)")
    sp.add_argument("spec", help="the sweep's TOML spec (examples/sweep_friction.toml)")
    sp.add_argument("--executor", choices=("local", "dask"), default="local",
                    help="local: the compiled batch in this process; dask: a LocalCluster or --scheduler")
    sp.add_argument("--scheduler", default=None, help="an existing dask scheduler, tcp://host:8786")
    sp.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default 2)")
    sp.add_argument("--out", default="ballplate-sweep", help="output folder (default ./ballplate-sweep)")
    sp.add_argument("--resume", action="store_true", help="skip the chunks an interrupted sweep finished")
    sp.add_argument("--json", action="store_true", help="print the summary as JSON")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=_cmd_sweep)
