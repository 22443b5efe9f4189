"""Numba kernels of the A* planner: a binary heap on flat arrays, resumable search.

Why compiled: a grid A* does a few dozen tiny operations (8 neighbour checks, a
heap sift per push) per expanded cell; in CPython each costs ~0.1-1 us, so a
1000x1000 corner-to-corner search (~10^5..10^6 expansions) takes many seconds.
numba turns the same loop into machine code (``bench/bench_astar.py`` prints the
measured ratios). Kernels are pure functions of their array arguments
(``cache=True``: compiled once per machine, then loaded from ``__pycache__``).

Layout
------
The grid is padded with a one-cell impassable border and flattened row-major:
``node = (iy + 1) * W + (ix + 1)`` with ``W = width + 2``. The border removes
every bounds check; neighbour offsets are constants.

Each cell carries a ``uint8`` class (the costmap cost) and a 256-entry table
``lut`` gives the step-cost multiplier of entering a cell of that class
(``lut < 0``: impassable). The open list is a 4-ary heap (shallower than a
binary heap: fewer cache misses per pop, measured ~2x faster here) of
``(key, node)`` with lazy deletion: a node improved while open is pushed again
and stale entries are skipped when popped (the closed flag). The key is
``f - TIE_BREAK * g``: among equal f the deeper node pops first. The shift can
reorder entries whose f differ by less than ``TIE_BREAK * g`` only, so the
returned cost exceeds the optimum by at most ``TIE_BREAK * g_max`` (1e-12 per
cell of cost: < 1e-8 cells on a 1000 x 1000 grid), far below every tolerance
used (1e-6).

The heap and the neighbours are indexed with unsigned integers (``np.uint64``): a signed index makes
every access test for a negative, wrap-around index, and none of these can be negative (measured
~15 % of the search on the heap alone).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SQRT2 = math.sqrt(2.0)
TIE_BREAK = 1e-12

#: status codes returned by :func:`astar_run`
FOUND = 0
EXHAUSTED = 1
BUDGET = 2
HEAP_FULL = 3

#: node states
NEW = 0
CLOSED = 2


@njit(cache=True, inline="always")
def _octile(x, y, gx, gy):
    dx = abs(x - gx)
    dy = abs(y - gy)
    if dx < dy:
        return (dy - dx) + SQRT2 * dx
    return (dx - dy) + SQRT2 * dy


@njit(cache=True, inline="always")
def _push(heap_k, heap_n, n, key, node):
    i = n
    while i > 0:
        p = (i - 1) >> 2
        if key < heap_k[np.uint64(p)]:
            heap_k[np.uint64(i)] = heap_k[np.uint64(p)]
            heap_n[np.uint64(i)] = heap_n[np.uint64(p)]
            i = p
        else:
            break
    heap_k[np.uint64(i)] = key
    heap_n[np.uint64(i)] = node


@njit(cache=True)
def astar_init(start, W, gx, gy, use_heuristic, g, parent, state, heap_k, heap_n, counters):
    """Reset the search state and push ``start`` (g = 0)."""
    g[:] = np.inf
    state[:] = NEW
    g[start] = 0.0
    parent[start] = -1
    sx = start % W
    sy = start // W
    heap_k[0] = _octile(sx, sy, gx, gy) if use_heuristic else 0.0
    heap_n[0] = start
    counters[0] = 1  # heap size
    counters[1] = 0  # expanded (closed) nodes
    counters[2] = -1  # node found


@njit(cache=True)
def astar_run(cls, lut, W, goal, gx, gy, use_heuristic, g, parent, state, heap_k, heap_n, counters, budget):
    """Expand up to ``budget`` nodes of an A* search in progress.

    Parameters
    ----------
    cls : uint8[:]
        Padded, flattened cell classes (costmap costs); the border must be impassable.
    lut : float64[256]
        Step-cost multiplier per class, ``1 + alpha * cost / 252``; negative = impassable.
    W : int
        Padded width (``width + 2``).
    goal : int
        Target node, or -1 to expand everything reachable (Dijkstra, h = 0).
    gx, gy : int
        Goal column/row in padded coordinates, for the octile heuristic.

    Returns
    -------
    int
        FOUND, EXHAUSTED (open list empty: no path), BUDGET (call again) or
        HEAP_FULL (grow the heap arrays and call again).

    Notes
    -----
    Moves: 8-connected, cardinal length 1, diagonal sqrt(2) [cells]; a diagonal
    move needs both orthogonally adjacent cells passable (no corner cutting).
    Step cost = length * lut[cls[target]]; the multiplier is >= 1, so the
    octile heuristic is admissible and consistent and a closed node's g is optimal.
    """
    n = counters[0]
    expanded = counters[1]
    cap = heap_n.shape[0]
    done = 0
    Wu = np.uint64(W)
    ONE = np.uint64(1)  # (uint64 + int64 would give float64)
    while n > 0:
        if done >= budget or n + 8 > cap:
            counters[0] = n
            counters[1] = expanded
            return BUDGET if done >= budget else HEAP_FULL
        node = heap_n[0]
        # pop the root: sift the last entry down from the top
        n -= 1
        if n > 0:
            lk = heap_k[np.uint64(n)]
            ln = heap_n[np.uint64(n)]
            i = 0
            while True:
                c = 4 * i + 1
                if c >= n:
                    break
                best = c
                bk = heap_k[np.uint64(c)]
                e = min(c + 4, n)
                for j in range(c + 1, e):
                    if heap_k[np.uint64(j)] < bk:
                        bk = heap_k[np.uint64(j)]
                        best = j
                if bk < lk:
                    heap_k[np.uint64(i)] = bk
                    heap_n[np.uint64(i)] = heap_n[np.uint64(best)]
                    i = best
                else:
                    break
            heap_k[np.uint64(i)] = lk
            heap_n[np.uint64(i)] = ln
        if state[node] == CLOSED:
            continue  # stale duplicate
        state[node] = CLOSED
        expanded += 1
        done += 1
        if node == goal:
            counters[0] = n
            counters[1] = expanded
            counters[2] = node
            return FOUND
        # (an unsigned 32-bit division, cheaper than the signed 64-bit one with floor semantics that node // W
        # compiles to: node < 2**31, as the int32 parent links already require)
        y = np.uint32(node) // np.uint32(W)
        x = node - y * W
        # neighbours indexed with unsigned integers: a signed index costs a check for a negative (wrap-around)
        # index at every access, and the border already keeps every neighbour inside the grid
        un = np.uint64(node)
        gn = g[un]
        # multipliers and passability of the 4 orthogonal neighbours (also the corner rule of the diagonals)
        me = lut[cls[un + ONE]]
        mw = lut[cls[un - ONE]]
        mn = lut[cls[un + Wu]]
        ms = lut[cls[un - Wu]]
        pe = me >= 0.0
        pw = mw >= 0.0
        pn = mn >= 0.0
        ps = ms >= 0.0
        # the 8 moves written out, in the order E, W, N, S, NE, SE, NW, SW (a loop over k with a branch per
        # move cost ~13 %); a cardinal move's multiplier is the one just read
        if pe:
            nb = un + ONE
            if state[nb] != CLOSED:
                cand = gn + 1.0 * me
                if cand < g[nb]:
                    g[nb] = cand
                    parent[nb] = node
                    f = cand + _octile(x + 1, y, gx, gy) if use_heuristic else cand
                    _push(heap_k, heap_n, n, f - TIE_BREAK * cand, nb)
                    n += 1
        if pw:
            nb = un - ONE
            if state[nb] != CLOSED:
                cand = gn + 1.0 * mw
                if cand < g[nb]:
                    g[nb] = cand
                    parent[nb] = node
                    f = cand + _octile(x - 1, y, gx, gy) if use_heuristic else cand
                    _push(heap_k, heap_n, n, f - TIE_BREAK * cand, nb)
                    n += 1
        if pn:
            nb = un + Wu
            if state[nb] != CLOSED:
                cand = gn + 1.0 * mn
                if cand < g[nb]:
                    g[nb] = cand
                    parent[nb] = node
                    f = cand + _octile(x, y + 1, gx, gy) if use_heuristic else cand
                    _push(heap_k, heap_n, n, f - TIE_BREAK * cand, nb)
                    n += 1
        if ps:
            nb = un - Wu
            if state[nb] != CLOSED:
                cand = gn + 1.0 * ms
                if cand < g[nb]:
                    g[nb] = cand
                    parent[nb] = node
                    f = cand + _octile(x, y - 1, gx, gy) if use_heuristic else cand
                    _push(heap_k, heap_n, n, f - TIE_BREAK * cand, nb)
                    n += 1
        if pe and pn:
            nb = un + Wu + ONE
            if state[nb] != CLOSED:
                m = lut[cls[nb]]
                if m >= 0.0:
                    cand = gn + SQRT2 * m
                    if cand < g[nb]:
                        g[nb] = cand
                        parent[nb] = node
                        f = cand + _octile(x + 1, y + 1, gx, gy) if use_heuristic else cand
                        _push(heap_k, heap_n, n, f - TIE_BREAK * cand, nb)
                        n += 1
        if pe and ps:
            nb = un - Wu + ONE
            if state[nb] != CLOSED:
                m = lut[cls[nb]]
                if m >= 0.0:
                    cand = gn + SQRT2 * m
                    if cand < g[nb]:
                        g[nb] = cand
                        parent[nb] = node
                        f = cand + _octile(x + 1, y - 1, gx, gy) if use_heuristic else cand
                        _push(heap_k, heap_n, n, f - TIE_BREAK * cand, nb)
                        n += 1
        if pw and pn:
            nb = un + Wu - ONE
            if state[nb] != CLOSED:
                m = lut[cls[nb]]
                if m >= 0.0:
                    cand = gn + SQRT2 * m
                    if cand < g[nb]:
                        g[nb] = cand
                        parent[nb] = node
                        f = cand + _octile(x - 1, y + 1, gx, gy) if use_heuristic else cand
                        _push(heap_k, heap_n, n, f - TIE_BREAK * cand, nb)
                        n += 1
        if pw and ps:
            nb = un - Wu - ONE
            if state[nb] != CLOSED:
                m = lut[cls[nb]]
                if m >= 0.0:
                    cand = gn + SQRT2 * m
                    if cand < g[nb]:
                        g[nb] = cand
                        parent[nb] = node
                        f = cand + _octile(x - 1, y - 1, gx, gy) if use_heuristic else cand
                        _push(heap_k, heap_n, n, f - TIE_BREAK * cand, nb)
                        n += 1
    counters[0] = 0
    counters[1] = expanded
    return EXHAUSTED


@njit(cache=True)
def reconstruct(parent, node):
    """Nodes from the start to ``node`` following ``parent`` links."""
    count = 0
    cur = node
    while cur != -1:
        count += 1
        cur = parent[cur]
    out = np.empty(count, dtype=np.int64)
    cur = node
    i = count - 1
    while cur != -1:
        out[i] = cur
        i -= 1
        cur = parent[cur]
    return out
