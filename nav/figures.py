"""Plotly figure of a navigation run: map with costmap inflation, global paths, local plans over time,
the driven trajectory, lidar hits and obstacles, beside the tracking errors and speeds over time.

The HTML file references a ``plotly.min.js`` written next to it by plotly itself
(``include_plotlyjs="directory"``): the figure works offline, nothing is loaded from a CDN.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from common.angles import wrap_angle
from nav.navigator import NAV_STATES


def _obstacle_outline(o: dict) -> tuple[np.ndarray, np.ndarray]:
    if o["shape"] == "circle":
        a = np.linspace(0, 2 * math.pi, 40)
        return o["x_m"] + o["radius_m"] * np.cos(a), o["y_m"] + o["radius_m"] * np.sin(a)
    w, h, yaw = o["width_m"] / 2, o["height_m"] / 2, o.get("yaw_rad", 0.0)
    c, s = math.cos(yaw), math.sin(yaw)
    pts = np.array([[-w, -h], [w, -h], [w, h], [-w, h], [-w, -h]])
    return o["x_m"] + c * pts[:, 0] - s * pts[:, 1], o["y_m"] + s * pts[:, 0] + c * pts[:, 1]


def navigation_figure(result, max_local_plans: int = 40, max_scan_points: int = 15000):
    """Build the figure of a :class:`nav.navsim.NavResult` (returns a ``plotly.graph_objects.Figure``)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    sim = result.sim
    rec = result.record
    m = result.metrics
    occ = sim.occupancy_map
    costs = sim.costmap.costs.astype(float)
    ix = np.arange(occ.width)
    iy = np.arange(occ.height)
    xs_c, _ = occ.cell_to_world(ix, np.zeros_like(ix))
    _, ys_c = occ.cell_to_world(np.zeros_like(iy), iy)
    static_occ = occ.occupied_mask
    shown = np.where(costs >= 255, np.nan, costs)
    shown[static_occ] = 300.0  # static walls drawn darker than the lethal cost
    fig = make_subplots(rows=3, cols=2, column_widths=[0.62, 0.38], specs=[[{"rowspan": 3}, {}], [None, {}],
                                                                           [None, {}]],
                        subplot_titles=("map, costmap, paths, lidar", "tracking error (controller vs local reference)",
                                        "speed v and reference v_r", "navigator state"),
                        horizontal_spacing=0.07, vertical_spacing=0.09)
    fig.add_trace(go.Heatmap(x=xs_c, y=ys_c, z=shown, colorscale=[[0, "#ffffff"], [0.5, "#c6dbef"],
                                                                  [0.84, "#6baed6"], [0.85, "#08519c"],
                                                                  [1.0, "#222222"]],
                             zmin=0, zmax=300, showscale=False, name="costmap",
                             hovertemplate="x %{x:.2f} m<br>y %{y:.2f} m<br>cost %{z}<extra>costmap</extra>"),
                  row=1, col=1)
    # lidar hits
    hits = [p for _, p in rec.scan_hits if len(p)]
    if hits:
        step = max(1, len(hits) // 40)
        pts = np.vstack(hits[::step])
        if len(pts) > max_scan_points:
            pts = pts[np.linspace(0, len(pts) - 1, max_scan_points).astype(int)]
        fig.add_trace(go.Scattergl(x=pts[:, 0], y=pts[:, 1], mode="markers", marker={"size": 2, "color": "#e6550d"},
                                   name="lidar hits", opacity=0.5), row=1, col=1)
    # global paths
    for i, (t, p) in enumerate(rec.global_paths):
        last = i == len(rec.global_paths) - 1
        fig.add_trace(go.Scatter(x=p[:, 0], y=p[:, 1], mode="lines",
                                 line={"color": "#31a354", "width": 3 if last else 1, "dash": None if last else "dot"},
                                 name="global path" if last else f"global path t={t:.1f}s", legendgroup="global",
                                 showlegend=last or i == 0, opacity=1.0 if last else 0.5), row=1, col=1)
    # local plans over time
    lps = rec.local_plans
    if lps:
        idx = np.unique(np.linspace(0, len(lps) - 1, min(max_local_plans, len(lps))).astype(int))
        xs_l, ys_l = [], []
        for i in idx:
            p = lps[i][1]
            xs_l += list(p[:, 0]) + [None]
            ys_l += list(p[:, 1]) + [None]
        fig.add_trace(go.Scatter(x=xs_l, y=ys_l, mode="lines", line={"color": "#756bb1", "width": 1},
                                 name="local plans (over time)", opacity=0.6), row=1, col=1)
    st = np.asarray(rec.state).reshape(-1, 5)
    t = np.asarray(rec.t_s)
    if len(st):
        fig.add_trace(go.Scatter(x=st[:, 0], y=st[:, 1], mode="lines", line={"color": "#000000", "width": 2},
                                 name="robot trajectory", customdata=t,
                                 hovertemplate="t %{customdata:.2f} s<br>x %{x:.3f}<br>y %{y:.3f}<extra></extra>"),
                      row=1, col=1)
    # obstacles: last seen outline, and the tracks of moving ones
    if rec.obstacles:
        last = {}
        tracks: dict[str, list] = {}
        for _, obs in rec.obstacles:
            for o in obs:
                last[o["id"]] = o
                tracks.setdefault(o["id"], []).append((o["x_m"], o["y_m"]))
        for oid, o in last.items():
            ox, oy = _obstacle_outline(o)
            fig.add_trace(go.Scatter(x=ox, y=oy, mode="lines", fill="toself", line={"color": "#a50f15"},
                                     name=f"obstacle {oid}", legendgroup="obst"), row=1, col=1)
            tr = np.array(tracks[oid])
            if np.ptp(tr, axis=0).max() > 0.05:
                fig.add_trace(go.Scatter(x=tr[:, 0], y=tr[:, 1], mode="lines", line={"color": "#a50f15", "dash": "dot"},
                                         name=f"track {oid}", legendgroup="obst", showlegend=False), row=1, col=1)
    w = result.world
    sx, sy, sth = w.robot.start
    fig.add_trace(go.Scatter(x=[sx], y=[sy], mode="markers", marker={"symbol": "circle", "size": 10, "color": "#3182bd"},
                             name="start"), row=1, col=1)
    if m.get("goal"):
        gx, gy, gth = m["goal"]
        fig.add_trace(go.Scatter(x=[gx], y=[gy], mode="markers", marker={"symbol": "star", "size": 14, "color": "#fdae6b",
                                                                          "line": {"color": "#000", "width": 1}},
                                 name="goal"), row=1, col=1)
        a = np.linspace(0, 2 * math.pi, 60)
        tol = w.navigator.xy_goal_tolerance_m
        fig.add_trace(go.Scatter(x=gx + tol * np.cos(a), y=gy + tol * np.sin(a), mode="lines",
                                 line={"color": "#fdae6b"}, name="goal tolerance", showlegend=False), row=1, col=1)
    # time series
    if len(st):
        ref = np.asarray(rec.ref).reshape(-1, 3)
        e = st[:, :3] - ref
        e[:, 2] = wrap_angle(e[:, 2])
        fig.add_trace(go.Scatter(x=t, y=e[:, 0] * 100, name="e_x [cm]", line={"width": 1}), row=1, col=2)
        fig.add_trace(go.Scatter(x=t, y=e[:, 1] * 100, name="e_y [cm]", line={"width": 1}), row=1, col=2)
        fig.add_trace(go.Scatter(x=t, y=np.degrees(e[:, 2]), name="e_θ [deg]", line={"width": 1}), row=1, col=2)
        rv = np.asarray(rec.ref_vel).reshape(-1, 3)
        v_r = rv[:, 0] * np.cos(ref[:, 2]) + rv[:, 1] * np.sin(ref[:, 2])
        fig.add_trace(go.Scatter(x=t, y=st[:, 3], name="v [m/s]", line={"width": 1.5}), row=2, col=2)
        fig.add_trace(go.Scatter(x=t, y=v_r, name="v_r [m/s]", line={"width": 1, "dash": "dash"}), row=2, col=2)
        code = np.array([NAV_STATES.index(s) for s in rec.nav_state])
        fig.add_trace(go.Scatter(x=t, y=code, mode="lines", line={"shape": "hv"}, name="nav_state"), row=3, col=2)
        fig.update_yaxes(tickvals=list(range(len(NAV_STATES))), ticktext=list(NAV_STATES), row=3, col=2)
    fig.update_xaxes(title_text="x [m]", row=1, col=1)
    fig.update_yaxes(title_text="y [m]", scaleanchor="x", scaleratio=1, row=1, col=1)
    fig.update_xaxes(title_text="t [s]", row=3, col=2)
    summary = (f"{w.name} · {m['controller_id']} · local planner {m['local_planner']} · "
               f"reached={m['reached_goal']} t={m['time_to_goal_s']} s · "
               f"final d={_fmt(m.get('final_goal_distance_m'), 3)} m · min clearance {_fmt(m.get('min_clearance_m'), 3)} m "
               f"· collisions {m['collisions']} · replans {m['replans']}")
    fig.update_layout(title={"text": summary, "font": {"size": 13}}, height=820, template="plotly_white",
                      legend={"orientation": "h", "y": -0.08})
    # zoom the map onto what happened
    if len(st):
        pts = [st[:, :2]] + [p[:, :2] for _, p in rec.global_paths]
        allp = np.vstack(pts)
        lo, hi = allp.min(axis=0) - 1.5, allp.max(axis=0) + 1.5
        fig.update_xaxes(range=[lo[0], hi[0]], row=1, col=1)
        fig.update_yaxes(range=[lo[1], hi[1]], row=1, col=1)
    return fig


def _fmt(v, nd):
    return "n/a" if v is None else f"{v:.{nd}f}"


def write_navigation_html(result, path: Path) -> Path:
    """Write the figure to ``path``; ``plotly.min.js`` goes next to it (offline, no CDN)."""
    import plotly.io as pio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = navigation_figure(result)
    pio.write_html(fig, str(path), include_plotlyjs="directory", full_html=True, auto_open=False)
    return path


def mapping_figure(result):
    """The figure of a :class:`nav.mapping.MappingResult`: the built map over the true one, and the true,
    estimated and dead-reckoned paths (returns a ``plotly.graph_objects.Figure``)."""
    import plotly.graph_objects as go

    truth = result.sim.occupancy_map
    built = result.built_map
    rec = result.record
    m = result.metrics
    fig = go.Figure()

    def centres(occ):
        ix, iy = np.arange(occ.width), np.arange(occ.height)
        xs, _ = occ.cell_to_world(ix, np.zeros_like(ix))
        _, ys = occ.cell_to_world(np.zeros_like(iy), iy)
        return xs, ys

    xs_t, ys_t = centres(truth)
    fig.add_trace(go.Heatmap(x=xs_t, y=ys_t, z=np.where(truth.occupied_mask, 1.0, np.nan),
                             colorscale=[[0, "#bbbbbb"], [1, "#bbbbbb"]], showscale=False, name="true map",
                             hovertemplate="x %{x:.2f} m<br>y %{y:.2f} m<extra>true wall</extra>"))
    xs_b, ys_b = centres(built)
    z = np.where(built.grid < 0, np.nan, np.where(built.occupied_mask, 2.0, 0.0))
    fig.add_trace(go.Heatmap(x=xs_b, y=ys_b, z=z, colorscale=[[0, "#e8f1fa"], [1, "#08306b"]], zmin=0, zmax=2,
                             opacity=0.75, showscale=False, name="built map",
                             hovertemplate="x %{x:.2f} m<br>y %{y:.2f} m<extra>built map</extra>"))
    xs = np.asarray(rec.state).reshape(-1, 5)
    xm = np.asarray(rec.measured).reshape(-1, 5)
    od = np.asarray(rec.odometry).reshape(-1, 3)
    step = max(1, len(xs) // 4000)
    for arr, name, color, dash in ((xs, "true path", "#2ca02c", "solid"), (xm, "estimated path", "#d62728", "dot"),
                                   (od, "dead reckoning", "#ff7f0e", "dash")):
        if len(arr):
            fig.add_trace(go.Scatter(x=arr[::step, 0], y=arr[::step, 1], mode="lines", name=name,
                                     line={"color": color, "dash": dash, "width": 2}))
    route = np.asarray(result.route, dtype=float).reshape(-1, 2)
    fig.add_trace(go.Scatter(x=route[:, 0], y=route[:, 1], mode="markers+text", name="route",
                             text=[str(i + 1) for i in range(len(route))], textposition="top center",
                             marker={"symbol": "x", "size": 10, "color": "#000000"}))
    fig.update_layout(
        title=(f"{m['world']}: ATE RMS {_fmt(m['ate_rms_m'], 3)} m (dead reckoning {_fmt(m['odometry_ate_rms_m'], 3)} m), "
               f"map agreement {_fmt(m['map_agreement'], 3)}, occupied IoU {_fmt(m['map_occupied_iou'], 2)}, "
               f"{m['scans']} scans, reached {m['reached']}"),
        xaxis={"title": "x [m]", "scaleanchor": "y"}, yaxis={"title": "y [m]"}, template="plotly_white",
        height=800)
    return fig


def write_mapping_html(result, path: Path) -> Path:
    """Write :func:`mapping_figure` to ``path``; ``plotly.min.js`` goes next to it (offline, no CDN)."""
    import plotly.io as pio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pio.write_html(mapping_figure(result), str(path), include_plotlyjs="directory", full_html=True, auto_open=False)
    return path
