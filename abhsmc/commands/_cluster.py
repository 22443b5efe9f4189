"""The options of the commands that run on a Dask cluster (``sweep``, ``montecarlo``), checked alike."""

from __future__ import annotations

import argparse
import os

from abhsmc.errors import UserError

#: local worker processes per CPU at most: past that they only wait for each other (and a typo such as
#: ``--workers 99999`` started a cluster that never came up)
WORKERS_PER_CPU = 8


def check_cluster_options(args: argparse.Namespace) -> None:
    """Refuse ``--scheduler`` with ``--workers``, and a ``--workers`` outside 1 .. WORKERS_PER_CPU per CPU."""
    if args.scheduler is not None and args.workers is not None:
        raise UserError("give either --scheduler (an existing cluster) or --workers (a local one), not both")
    if args.workers is None:
        return
    cap = WORKERS_PER_CPU * (os.cpu_count() or 1)
    if not 1 <= args.workers <= cap:
        raise UserError(f"--workers must be 1 to {cap} ({WORKERS_PER_CPU} per CPU of this machine), got "
                        f"{args.workers}; for more, start a Dask cluster and give its --scheduler")
