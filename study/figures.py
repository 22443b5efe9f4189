"""Interactive plotly figures of the study (HTML, no internet needed to view them).

Every HTML file references one shared ``plotly.min.js`` written next to it by plotly itself
(``include_plotlyjs="directory"``), so a whole output directory works offline and the bundle is stored
once rather than in each file.

Figures mirror the paper's Figures 8, 9 and 11–14: the path in the plane with the reference, x, y, θ
over time and their errors, the three controllers overlaid; a drop-down picks the plant mode
(paper/realistic) and the law variant (literal/corrected).  A second kind of figure shows the RBF
estimates f̂1, f̂2 against the true f1, f2 (eq. 32 against eq. 2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.angles import wrap_angle
from controller import registry
from controller.registry import PAPER_CONTROLLER_IDS

#: line colours of the paper's controllers, in the order of :data:`controller.registry.PAPER_CONTROLLER_IDS`
CONTROLLER_COLORS = dict(zip(PAPER_CONTROLLER_IDS, ("#d62728", "#1f77b4", "#2ca02c"), strict=True))
#: display names, from the registry
CONTROLLER_LABELS = {cid: registry.label(cid) for cid in PAPER_CONTROLLER_IDS}
MAX_POINTS = 1000


@dataclass(frozen=True)
class RunView:
    """What a figure needs of one run (arrays as recorded by the engine).

    Attributes
    ----------
    controller, mode, variant : str
        Labels of the run.
    t_s : (K,) array
        Sample times [s].
    state : (K, 5) array
        ``[x, y, theta, v, omega]``.
    reference : (K, >=3) array
        ``[x_r, y_r, theta_r, ...]``.
    f_true, f_hat : (K, 2) arrays or None
        True ``f1, f2`` [m/s²] and the controller's estimates (None when it has none).
    w_norm : (K,) array or None
        Norm of the RBF output weights (boundedness of the adaptation, eq. 43 with projection).
    """

    controller: str
    mode: str
    variant: str
    t_s: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    f_true: np.ndarray | None = None
    f_hat: np.ndarray | None = None
    w_norm: np.ndarray | None = None


def _decimate(k: int, max_points: int = MAX_POINTS) -> np.ndarray:
    step = max(1, int(np.ceil(k / max_points)))
    idx = np.arange(0, k, step)
    if idx[-1] != k - 1:
        idx = np.append(idx, k - 1)
    return idx


def _f32(a: np.ndarray) -> dict:
    """plotly.js typed-array encoding (``dtype`` + base64 ``bdata``) of ``a`` as float32.

    About 4x smaller than a JSON number list and parsed without text conversion by the browser.
    """
    import base64

    arr = np.ascontiguousarray(np.asarray(a, dtype="<f4"))
    return {"dtype": "f4", "bdata": base64.b64encode(arr.tobytes()).decode("ascii")}


def _combos(runs: Sequence[RunView]) -> list[tuple[str, str]]:
    seen: list[tuple[str, str]] = []
    for r in runs:
        key = (r.mode, r.variant)
        if key not in seen:
            seen.append(key)
    return seen


def _dropdown(combos: list[tuple[str, str]], owner: list[tuple[str, str] | None]) -> list[dict]:
    """Buttons showing the traces of one (mode, variant); ``owner[i] is None`` = always visible."""
    buttons = []
    for combo in combos:
        visible = [o is None or o == combo for o in owner]
        buttons.append({"label": f"{combo[0]} mode, {combo[1]} law", "method": "restyle",
                        "args": [{"visible": visible}]})
    return [{"buttons": buttons, "direction": "down", "x": 0.0, "xanchor": "left", "y": 1.12,
             "yanchor": "top", "showactive": True}]


def _scatter(x, y, xaxis: str, yaxis: str, **kw) -> dict:
    """A plain scatter-trace dict (figures are built as dicts: plotly's validation is the slow part)."""
    return {"type": "scatter", "mode": "lines", "x": _f32(x), "y": _f32(y), "xaxis": xaxis, "yaxis": yaxis, **kw}


def _template() -> dict:
    import plotly.io as pio

    return pio.templates["plotly_white"].to_plotly_json()


def _subplot_layout(rows: int, cols: int, **kw) -> dict:
    from plotly.subplots import make_subplots

    return make_subplots(rows=rows, cols=cols, **kw).layout.to_plotly_json()


#: axis ids of the tracking figure: plane, then (row, col) of the x/y/theta and error panels
_TRACK_AXES = {"plane": ("x", "y"), (1, 2): ("x2", "y2"), (1, 3): ("x3", "y3"), (2, 2): ("x4", "y4"),
               (2, 3): ("x5", "y5"), (3, 2): ("x6", "y6"), (3, 3): ("x7", "y7")}


def tracking_figure(runs: Sequence[RunView], title: str) -> dict:
    """Trajectory in the plane, x/y/θ and their errors over time, controllers overlaid.

    Parameters
    ----------
    runs : sequence of RunView
        Runs of one trajectory and case (any controllers, modes and variants).  The reference of the
        first run is drawn as the dashed black line.
    title : str
        Figure title.

    Returns
    -------
    dict
        A plotly figure dict (``data``, ``layout``), written by :func:`write_html`.
    """
    layout = _subplot_layout(
        3, 3, column_widths=[0.4, 0.3, 0.3],
        specs=[[{"rowspan": 3}, {}, {}], [None, {}, {}], [None, {}, {}]],
        subplot_titles=("path in the plane", "x [m]", "e_x = x − x_r [m]", "y [m]", "e_y = y − y_r [m]",
                        "θ [rad]", "e_θ = wrap(θ − θ_r) [rad]"),
        horizontal_spacing=0.06, vertical_spacing=0.08,
    )
    data: list[dict] = []
    combos = _combos(runs)
    owner: list[tuple[str, str] | None] = []
    ref_run = runs[0]
    idx = _decimate(ref_run.t_s.size)
    t = ref_run.t_s[idx]
    ref = ref_run.reference[idx]
    line = {"color": "black", "dash": "dash", "width": 1.5}
    data.append(_scatter(ref[:, 0], ref[:, 1], *_TRACK_AXES["plane"], name="reference", line=line,
                         legendgroup="ref"))
    for row, j in ((1, 0), (2, 1), (3, 2)):
        data.append(_scatter(t, ref[:, j], *_TRACK_AXES[(row, 2)], line=line, legendgroup="ref",
                             showlegend=False, name="reference"))
    owner += [None] * 4
    first = combos[0] if combos else None
    for r in runs:
        combo = (r.mode, r.variant)
        idx = _decimate(r.t_s.size)
        t = r.t_s[idx]
        s = r.state[idx]
        ref = r.reference[idx]
        errs = (s[:, 0] - ref[:, 0], s[:, 1] - ref[:, 1], wrap_angle(s[:, 2] - ref[:, 2]))
        color = CONTROLLER_COLORS.get(r.controller, None)
        name = CONTROLLER_LABELS.get(r.controller, r.controller)
        common = {"legendgroup": r.controller, "line": {"color": color, "width": 1.6}, "name": name,
                  "visible": combo == first}
        data.append(_scatter(s[:, 0], s[:, 1], *_TRACK_AXES["plane"], showlegend=True, **common))
        for row, j in ((1, 0), (2, 1), (3, 2)):
            data.append(_scatter(t, s[:, j], *_TRACK_AXES[(row, 2)], showlegend=False, **common))
            data.append(_scatter(t, errs[j], *_TRACK_AXES[(row, 3)], showlegend=False, **common))
        owner += [combo] * 7
    layout["xaxis"]["title"] = {"text": "x [m]"}
    layout["yaxis"].update({"title": {"text": "y [m]"}, "scaleanchor": "x", "scaleratio": 1})
    for ax in ("xaxis6", "xaxis7"):
        layout[ax]["title"] = {"text": "t [s]"}
    layout.update({"title": {"text": title, "x": 0.5}, "height": 760, "template": _template(),
                   "updatemenus": _dropdown(combos, owner), "legend": {"orientation": "h", "y": -0.08}})
    return {"data": data, "layout": layout}


def rbf_figure(runs: Sequence[RunView], title: str) -> dict:
    """RBF estimates f̂1, f̂2 against the true f1, f2, and the weight norm, over time.

    Runs without estimates are skipped; the third panel shows ``w_norm`` where given.
    """
    runs = [r for r in runs if r.f_hat is not None and r.f_true is not None]
    layout = _subplot_layout(3, 1, shared_xaxes=True, vertical_spacing=0.07, row_heights=[0.4, 0.4, 0.2],
                             subplot_titles=("f1 = −θ̇·v·sinθ [m/s²]: true (dotted) and RBF estimate f̂1",
                                             "f2 = θ̇·v·cosθ [m/s²]: true (dotted) and RBF estimate f̂2",
                                             "‖Ŵ‖ (RBF output weights)"))
    data: list[dict] = []
    combos = _combos(runs)
    first = combos[0] if combos else None
    owner: list[tuple[str, str] | None] = []
    for r in runs:
        combo = (r.mode, r.variant)
        idx = _decimate(r.t_s.size)
        t = r.t_s[idx]
        color = CONTROLLER_COLORS.get(r.controller, None)
        name = CONTROLLER_LABELS.get(r.controller, r.controller)
        for row, (xa, ya) in ((1, ("x", "y")), (2, ("x2", "y2"))):
            data.append(_scatter(t, r.f_true[idx, row - 1], xa, ya, name=f"{name}: true f",
                                 legendgroup=r.controller + "true", showlegend=row == 1, visible=combo == first,
                                 line={"color": color, "dash": "dot", "width": 1.2}))
            data.append(_scatter(t, r.f_hat[idx, row - 1], xa, ya, name=f"{name}: estimate f̂",
                                 legendgroup=r.controller, showlegend=row == 1, visible=combo == first,
                                 line={"color": color, "width": 1.6}))
            owner += [combo, combo]
        if r.w_norm is not None:
            data.append(_scatter(t, r.w_norm[idx], "x3", "y3", name=f"{name}: ‖Ŵ‖", legendgroup=r.controller,
                                 showlegend=False, visible=combo == first, line={"color": color, "width": 1.6}))
            owner.append(combo)
    layout["xaxis3"]["title"] = {"text": "t [s]"}
    layout.update({"title": {"text": title, "x": 0.5}, "height": 760, "template": _template(),
                   "updatemenus": _dropdown(combos, owner), "legend": {"orientation": "h", "y": -0.12}})
    return {"data": data, "layout": layout}


def write_html(fig: dict, path: Path) -> Path:
    """Write figure dict ``fig`` to ``path``; the shared ``plotly.min.js`` goes next to it (offline viewing)."""
    import plotly.io as pio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pio.write_html(fig, str(path), include_plotlyjs="directory", full_html=True, auto_open=False, validate=False)
    return path


def lumped_figure(t_s: np.ndarray, runs: Sequence[tuple[str, np.ndarray, np.ndarray]], title: str) -> dict:
    """The lumped estimates Δ̂v, Δ̂ω of ABHSMC's lumped adaptation against the true Δv, Δω over time.

    Parameters
    ----------
    t_s : (K,) array
        Sample times [s].
    runs : sequence of (label, delta_hat (K, 2), delta_true (K, 2))
        One entry per run (:attr:`sim.engine.SimResult.delta_hat`, ``delta_true``); the true terms of the
        first run are drawn once per run in grey (dotted), the estimates in colour.
    title : str
        Figure title.
    """
    layout = _subplot_layout(2, 1, shared_xaxes=True, vertical_spacing=0.08,
                             subplot_titles=("Δv of v̇ = b₂ₙu₂ + Δv [m/s²]: true (grey) and estimate Δ̂v",
                                             "Δω of ω̇ = b₁ₙu₁ + Δω [rad/s²]: true (grey) and estimate Δ̂ω"))
    palette = ("#d62728", "#9467bd", "#ff7f0e", "#8c564b")
    idx = _decimate(np.asarray(t_s).size, 2000)
    t = np.asarray(t_s)[idx]
    data: list[dict] = []
    for i, (label, dh, dt_) in enumerate(runs):
        for row, (xa, ya) in ((0, ("x", "y")), (1, ("x2", "y2"))):
            data.append(_scatter(t, dt_[idx, row], xa, ya, name=f"{label}: true Δ", showlegend=row == 0,
                                 legendgroup=label + "true", line={"color": "#7f7f7f", "width": 1.0, "dash": "dot"}))
            data.append(_scatter(t, dh[idx, row], xa, ya, name=f"{label}: estimate Δ̂", showlegend=row == 0,
                                 legendgroup=label, line={"color": palette[i % len(palette)], "width": 1.6}))
    layout["xaxis2"]["title"] = {"text": "t [s]"}
    layout.update({"title": {"text": title, "x": 0.5}, "height": 640, "template": _template(),
                   "legend": {"orientation": "h", "y": -0.12}})
    return {"data": data, "layout": layout}
