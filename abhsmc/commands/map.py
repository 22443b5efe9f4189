"""``abhsmc map WORLD.yaml --out DIR [--route "x,y;x,y;..."]``: build a map while driving (Hector-style SLAM).

The robot drives the route (the world's ``mapping.route`` by default) with the navigation stack planning on
the map built so far (unknown cells passable, the lidar obstacle layer for safety); its pose comes from the
wheel odometry and the scan matcher (:class:`nav.localization.PoseEstimator`). Writes ``DIR/map.yaml`` +
``DIR/map.pgm`` (ROS map_server format, loadable by ``abhsmc plan`` and ``abhsmc nav``), ``DIR/metrics.json``
(``ate_rms_m``, ``ate_max_m``, ``odometry_ate_rms_m``, ``map_agreement``, ``map_occupied_iou``, ``scans``,
``scan_match_hz``, ``reached``, ...) and ``DIR/mapping.html`` (plotly, offline). Exit code 0 when every
waypoint was reached without a collision, 1 when the drive failed (lost track, no path, timeout, collision),
2 for bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from abhsmc.errors import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("world", type=Path, help="world YAML file with a 'mapping:' section (see examples/worlds/)")
    parser.add_argument("--route", default=None, metavar='"X,Y;X,Y;..."',
                        help="waypoints [m] to drive in order (overrides mapping.route); write --route=\"-1,2;3,4\" when the first number is negative")
    parser.add_argument("--max-time-s", type=float, default=None, help="simulated-time limit of the drive [s]")
    parser.add_argument("--seed", type=int, default=0, help="seed of the lidar noise and the wheel slip")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--no-figure", action="store_true", help="skip the HTML figure")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")


def run(args: argparse.Namespace) -> int:
    from nav.mapping import parse_route
    from nav.world import load_world
    from sim.world import WorldConfigError

    if args.max_time_s is not None and not (math.isfinite(args.max_time_s) and 0 < args.max_time_s <= 7200):
        raise UserError(f"--max-time-s must be in (0, 7200] seconds, got {args.max_time_s}")
    try:
        route = None if args.route is None else parse_route(args.route)
        world = load_world(args.world)
    except (WorldConfigError, ValueError) as exc:
        raise UserError(f"--route: {exc}" if isinstance(exc, ValueError) and args.route is not None
                        and not isinstance(exc, WorldConfigError) else str(exc)) from None
    if world.mapping is None:
        raise UserError(f"{args.world} has no 'mapping:' section; add mapping: {{route: [[x, y], ...]}} and "
                        "localization: {mode: scan_matching}")

    from abhsmc.commands._output import ensure_output_dir
    from nav.mapping import run_mapping
    from planner.maps import save_map

    ensure_output_dir(args.out)

    def progress(i, n, sim):
        if not args.quiet:
            est = sim.estimator
            print(f"waypoint {i}/{n} reached at t={sim.t_s:.1f} s, {est.scans} scans, "
                  f"{int(est.slam.occupancy_map().occupied_mask.sum())} occupied cells", file=sys.stderr, flush=True)

    try:
        result = run_mapping(world, route=route, seed=args.seed, max_time_s=args.max_time_s, progress=progress)
    except WorldConfigError as exc:
        raise UserError(str(exc)) from None
    except ValueError as exc:
        raise UserError(str(exc)) from None
    save_map(result.built_map, args.out / "map.yaml")
    m = dict(result.metrics)
    m["world_file"] = str(args.world)
    m["route"] = [list(p) for p in result.route]
    (args.out / "metrics.json").write_text(json.dumps(m, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    if not args.no_figure:
        from nav.figures import write_mapping_html

        write_mapping_html(result, args.out / "mapping.html")

    def f(v, nd=3):
        return "n/a" if v is None else f"{v:.{nd}f}"

    print(f"{world.name}: reached={m['reached']} waypoints={m['waypoints_reached']}/{m['waypoints']} "
          f"ate_rms_m={f(m['ate_rms_m'])} ate_max_m={f(m['ate_max_m'])} "
          f"odometry_ate_rms_m={f(m['odometry_ate_rms_m'])} map_agreement={f(m['map_agreement'])} "
          f"map_occupied_iou={f(m['map_occupied_iou'])} scans={m['scans']} scan_match_hz={f(m['scan_match_hz'], 0)} "
          f"collisions={m['collisions']} failure_reason={m['failure_reason']}")
    print(f"wrote {args.out / 'map.yaml'}, {args.out / 'map.pgm'}, {args.out / 'metrics.json'}"
          + ("" if args.no_figure else f" and {args.out / 'mapping.html'}"), file=sys.stderr)
    if m["collisions"]:
        print(f"abhsmc map: the footprint hit an obstacle {m['collisions']} time(s); counted as a failure (exit 1)",
              file=sys.stderr)
        return 1
    return 0 if m["reached"] else 1
