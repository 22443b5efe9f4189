"""``abhsmc sweep SCENARIO.yaml --set PATH=v1,v2 [--set ...] --out DIR``: a grid over keys of a scenario file.

See :mod:`study.sweep` for the grid, the records and the Dask distribution.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from abhsmc.errors import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", type=Path, help="scenario YAML file (see examples/scenarios/)")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=v1,v2,...",
                        help="a swept key: its dotted path in the scenario file and its values, e.g. "
                             "controller.gains.k2=10,25,50 (repeat for a grid)")
    parser.add_argument("--out", type=Path, required=True,
                        help="directory for sweep.json, sweep.csv and sweep.html")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                        help="send chunks of the grid to this running Dask scheduler")
    parser.add_argument("--workers", type=int, default=None,
                        help="start a local Dask cluster of N worker processes for the sweep")
    parser.add_argument("--no-figure", action="store_true", help="write no sweep.html")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from abhsmc.commands._output import ensure_output_dir
    from study import sweep as sw
    from study.progress import tqdm_progress
    from study.scenario import load_scenario_data

    if not args.sets:
        raise UserError("give at least one --set PATH=v1,v2,... (e.g. --set controller.gains.k2=10,25,50)")
    from abhsmc.commands._cluster import check_cluster_options

    check_cluster_options(args)
    sets: dict = {}
    for text in args.sets:
        path, values = sw.parse_set_option(text)
        if path in sets:
            raise UserError(f"--set {path} is given twice; give all its values in one --set")
        sets[path] = values
    data = load_scenario_data(args.scenario)
    sw.build_runs(data, sets, str(args.scenario), args.scenario.parent)  # every combination checked first
    ensure_output_dir(args.out)
    n = 1
    for v in sets.values():
        n *= len(v)
    t0 = time.perf_counter()
    with tqdm_progress(f"sweep ({n} runs)", disable=args.quiet) as progress:
        records = sw.run_sweep(data, sets, source=str(args.scenario), base_dir=args.scenario.parent,
                               progress=progress, scheduler=args.scheduler, workers=args.workers)
    wall = time.perf_counter() - t0
    written = []
    from study.provenance import provenance

    prov = provenance([g for r in records for g in r["provenance"]["gain_sets"]],
                      [s for r in records for s in r["provenance"]["seeds"]])
    doc = {"scenario": str(args.scenario), "sets": sets, "runs": len(records), "wall_s": wall, "provenance": prov,
           "records": records}
    p = args.out / "sweep.json"
    p.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    written.append(p)
    p = args.out / "sweep.csv"
    sw.write_sweep_csv(records, p)
    written.append(p)
    if not args.no_figure:
        from study.figures import write_html

        written.append(write_html(sw.sweep_figure(records, f"sweep of {args.scenario.name}"),
                                  args.out / "sweep.html"))
    where = (f"on {args.scheduler}" if args.scheduler else f"on {args.workers} local Dask workers" if args.workers
             else "in one engine batch")
    print(f"sweep: {len(records)} runs {where}, {wall:.1f} s wall; diverged: "
          f"{sum(bool(r['diverged']) for r in records)}")
    for p in written:
        print(f"wrote {p}")
    return 0
