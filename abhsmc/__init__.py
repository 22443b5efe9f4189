"""ABHSMC: 3-wheeled mobile robot controllers, navigation stack and telemetry monitor.

For notebooks and scripts::

    import abhsmc
    r = abhsmc.simulate("examples/scenarios/line_nominal_abhsmc.yaml")   # or a dict of the same schema
    r.metrics["iae_position_m_s"], r.t_s, r.state, r.to_dataframe(), r.figure()
    records = abhsmc.sweep("examples/scenarios/line_nominal_abhsmc.yaml", {"controller.gains.k2": [10, 25, 50]})
    runs = abhsmc.sweep("examples/scenarios/line_nominal_abhsmc.yaml", {"controller.gains.k2": [10, 50]}, traces=True)
    abhsmc.compare(runs).show()

(``docs/tutorial.md`` walks through it.)
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"


def simulate(scenario, progress: bool = False, controller=None):
    """Simulate one scenario.

    Parameters
    ----------
    scenario : str, path or dict
        A scenario YAML file, or a mapping of the same schema (see ``examples/scenarios/``).
    progress : bool
        Show a progress bar on stderr.
    controller : TrackingController or callable, optional
        A law written in Python: an object with ``step(state, reference, dt_s) -> [T1, T2]`` (the
        :class:`controller.interface.TrackingController` protocol; ``reset()`` is called first) or a
        function returning one.  It replaces the compiled law of ``controller.id`` on a per-step path
        (slower, ``docs/tutorial.md``); plant, disturbance, noise, records and metrics are the same.

    Returns
    -------
    study.result.RunResult
        ``metrics`` (the ``abhsmc run`` record), the trace arrays (``t_s``, ``state``, ``reference``,
        ``torque_nm``, ...), ``to_dataframe()``, ``figure()``.

    Raises
    ------
    study.scenario.ScenarioError
        An invalid scenario, with every problem and its location.
    """
    from study.progress import tqdm_progress
    from study.result import simulate_scenario

    with tqdm_progress("simulate", disable=not progress) as bar:
        return simulate_scenario(scenario, progress=bar if progress else None, controller=controller)


def sweep(scenario, grid: dict[str, list[Any]], workers: int | None = None, scheduler: str | None = None,
          progress: bool = False, traces: bool = False, controller=None) -> list:
    """Simulate every combination of ``grid`` (dotted scenario key -> values) in one engine batch.

    Parameters
    ----------
    scenario : str, path or dict
        The base scenario (file or mapping).
    grid : dict of str to list
        For example ``{"controller.gains.k2": [10, 25, 50], "plant.true_params.mass_kg": [10, 20]}``.
    workers, scheduler : optional
        Run on a local Dask cluster of ``workers`` processes, or on the scheduler at ``scheduler``.
    progress : bool
        Show a progress bar on stderr.
    traces : bool
        Return each combination as a :class:`study.result.RunResult` (its record under ``metrics``, the
        full trace beside it) instead of the record alone; runs in process (not with ``workers`` /
        ``scheduler``).
    controller : TrackingController or callable, optional
        A Python law for every combination (as in :func:`simulate`; an object is ``reset()`` before each
        run, a function called for a new one); in process.

    Returns
    -------
    list of dict, or list of study.result.RunResult with ``traces=True``
        One per combination, in grid order: ``params`` and every metric of ``abhsmc run``.
    """
    from pathlib import Path

    from study.progress import tqdm_progress
    from study.scenario import load_scenario_data
    from study.sweep import run_sweep

    if isinstance(scenario, dict):
        data, source, base = scenario, "scenario", None
    else:
        data, source, base = load_scenario_data(scenario), str(scenario), Path(scenario).parent
    if (traces or controller is not None) and (workers is not None or scheduler is not None):
        raise ValueError("sweep(traces=True) and sweep(controller=...) run in process; drop workers/scheduler, "
                         "or sweep on the cluster with the compiled laws and without traces")
    with tqdm_progress("sweep", disable=not progress) as bar:
        if traces or controller is not None:
            from study.sweep import run_sweep_traces

            return run_sweep_traces(data, grid, source=source, base_dir=base, progress=bar if progress else None,
                                    traces=traces, controller=controller)
        return run_sweep(data, grid, source=source, base_dir=base, progress=bar if progress else None,
                         scheduler=scheduler, workers=workers)


def compare(results, labels: list[str] | None = None, title: str = "comparison"):
    """Overlay runs in one figure: the paths, the position error, the heading error and the wheel torques.

    Parameters
    ----------
    results : list of study.result.RunResult
        From :func:`simulate` or :func:`sweep` with ``traces=True``.
    labels : list of str, optional
        One per result; default the swept ``params`` (or the scenario name and controller).
    title : str
        Figure title.

    Returns
    -------
    plotly.graph_objects.Figure
    """
    import plotly.graph_objects as go

    from study.result import compare_figure

    return go.Figure(compare_figure(results, labels, title))


def to_nlsys(controller: str | None = None, **kwargs: Any):
    """The plant, or the closed loop with the static BHSMC law, as a python-control ``NonlinearIOSystem``
    (:func:`abhsmc.nlsys.to_nlsys`; needs ``pip install 'abhsmc[research]'``)."""
    from abhsmc.nlsys import to_nlsys as _to_nlsys

    return _to_nlsys(controller, **kwargs)
