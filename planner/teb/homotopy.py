"""Homotopy-class exploration (after teb_local_planner's ``HomotopyClassPlanner``).

TEB builds a roadmap around obstacles and tells classes apart by their H-signature. Here the
candidates come from the obstacle cluster that blocks the corridor between robot and local
goal: one initial band passing it on the left, one on the right (lateral offsets around the
cluster's extent). Classes are told apart by a winding-number signature: for a band polyline
``p_0 … p_N`` and a representative point ``c`` of every blocking cluster,

    h(c) = Σ_k wrap(∠(p_{k+1} − c) − ∠(p_k − c))

Two bands with the same end points are homotopic w.r.t. the clusters iff all ``h`` agree up
to less than π (they differ by multiples of 2π otherwise; TEB's H-signature is the complex-
analytic version of the same invariant).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from common.angles import wrap_angle
from planner.teb.problem import ObstacleSet


@dataclass(frozen=True)
class Cluster:
    """A group of obstacles closer than the cluster gap, blocking the corridor."""

    indices: np.ndarray
    representative: np.ndarray  # (2,) a member centre, the one nearest to the corridor line
    along_m: float  # distance of the representative along the corridor from the start


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ab = b - a
    L2 = max(float(ab @ ab), 1e-12)
    t = np.clip(((p - a) @ ab) / L2, 0.0, 1.0)
    proj = a + t[:, None] * ab
    return np.hypot(*(p - proj).T), t


def _linked(centres: np.ndarray, radii: np.ndarray, gap_m: float) -> np.ndarray:
    """``links[i, j]``: the surfaces of obstacles ``i`` and ``j`` are closer than ``gap_m`` (``‖c_i − c_j‖ − ρ_i − ρ_j``).

    The distance is only computed for pairs whose axis offsets ``|Δx|``, ``|Δy|`` do not already rule the
    link out (``hypot`` dominated the clustering): ``‖Δ‖ ≥ |Δx|`` holds for the rounded ``hypot`` too, and
    the subtractions round monotonically, so a pair skipped here would have failed the test anyway.
    """
    dx = centres[:, 0, None] - centres[None, :, 0]
    dy = centres[:, 1, None] - centres[None, :, 1]
    ri, rj = radii[:, None], radii[None, :]
    maybe = (np.abs(dx) - ri - rj < gap_m) & (np.abs(dy) - ri - rj < gap_m)
    i, j = np.nonzero(maybe)
    links = np.zeros(maybe.shape, dtype=bool)
    links[i, j] = np.hypot(dx[i, j], dy[i, j]) - radii[i] - radii[j] < gap_m
    return links


@njit(cache=True)
def _component_labels(links):
    """Connected components of the undirected graph ``links | linksᵀ`` (k, k): ``(count, labels (k,))``.

    Components are numbered in the order of their lowest node, as ``scipy.sparse.csgraph.connected_components``
    numbers them (a depth-first search from every node not yet labelled, in index order).
    """
    k = links.shape[0]
    labels = np.full(k, -1, np.int64)
    stack = np.empty(k, np.int64)
    count = 0
    for v in range(k):
        if labels[v] >= 0:
            continue
        labels[v] = count
        stack[0] = v
        top = 1
        while top > 0:
            top -= 1
            u = stack[top]
            for w in range(k):
                if labels[w] < 0 and (links[u, w] or links[w, u]):
                    labels[w] = count
                    stack[top] = w
                    top += 1
        count += 1
    return count, labels


def blocking_clusters(obstacles: ObstacleSet, start_xy: np.ndarray, goal_xy: np.ndarray, *,
                      corridor_m: float, gap_m: float) -> list[Cluster]:
    """Clusters of obstacles whose clearance to the straight segment start→goal is below ``corridor_m``.

    Obstacles are linked when their surfaces are closer than ``gap_m`` (connected components);
    a cluster is blocking if any member is within the corridor. Sorted by distance along the
    corridor (nearest first).
    """
    if len(obstacles) == 0:
        return []
    c, r = obstacles.centres, obstacles.radii
    d_line, t = _point_segment_distance(c, start_xy, goal_xy)
    near = d_line - r < corridor_m + 2.0 * gap_m  # candidates (members of blocking clusters can be a bit off-line)
    idx = np.nonzero(near)[0]
    if len(idx) == 0:
        return []
    cc, rr = c[idx], r[idx]
    ncomp, labels = _component_labels(_linked(cc, rr, gap_m))
    L = float(np.hypot(*(goal_xy - start_xy)))
    out = []
    for k in range(ncomp):
        mem = idx[labels == k]
        dl = d_line[mem] - r[mem]
        if np.min(dl) >= corridor_m:
            continue
        j = mem[int(np.argmin(dl))]
        out.append(Cluster(mem, c[j].copy(), float(t[j] * L)))
    out.sort(key=lambda cl: cl.along_m)
    return out


def detour_waypoints(obstacles: ObstacleSet, cluster: Cluster, start_xy: np.ndarray, goal_xy: np.ndarray, *,
                     clearance_m: float) -> dict[str, np.ndarray]:
    """Way-points passing ``cluster`` on the left (+) and on the right (−) of the start→goal line.

    The lateral offset is the cluster's extent on that side plus ``clearance_m``; for clusters
    longer than 0.4 m along the line two way-points (at its first and last extent) are used.
    """
    ab = goal_xy - start_xy
    L = max(float(np.hypot(*ab)), 1e-9)
    u = ab / L
    nrm = np.array([-u[1], u[0]])
    c = obstacles.centres[cluster.indices]
    r = obstacles.radii[cluster.indices]
    lat = (c - start_xy) @ nrm
    lon = (c - start_xy) @ u
    lo, hi = float(np.min(lon - r)), float(np.max(lon + r))
    lo, hi = np.clip([lo, hi], 0.05 * L, 0.95 * L)
    stations = [0.5 * (lo + hi)] if hi - lo < 0.4 else [lo, hi]
    left = float(np.max(lat + r)) + clearance_m
    right = float(np.min(lat - r)) - clearance_m
    out = {}
    for name, off in (("left", max(left, clearance_m)), ("right", min(right, -clearance_m))):
        out[name] = np.array([start_xy + s * u + off * nrm for s in stations])
    return out


def winding_signature(xy: np.ndarray, representatives: np.ndarray) -> np.ndarray:
    """Winding angle of the polyline ``xy`` (N, 2) around each representative point (K, 2) [rad]."""
    if len(representatives) == 0:
        return np.zeros(0)
    rel = xy[None, :, :] - representatives[:, None, :]
    ang = np.arctan2(rel[..., 1], rel[..., 0])
    return np.sum(wrap_angle(np.diff(ang, axis=1)), axis=1)


def same_class(h1: np.ndarray, h2: np.ndarray) -> bool:
    """Whether two signatures (same representatives) denote the same homotopy class."""
    return bool(np.all(np.abs(h1 - h2) < np.pi))
