"""A plain per-state implementation of the features, written straight from the definitions.

``reference-conventions.md`` section 5, one state at a time, in the heading's own frame,
with Python loops and no shared code with ``mothfit.features.visibility`` (or its kernels) beyond the
grid and the transition kernel. It is the oracle of the tests and the baseline of
``analysis/bench_features.py``; it is slow on purpose (clarity over speed).

Two geometries: the code's (``"code"``, the default: field of view [w - pi/2, w + pi/2],
19 log-spaced segments) and the paper's (``"paper"``, the ``OSD[paper]`` features and Eq. 4:
"the entire field of view has a range of pi/2", "divided into 2m + 1 equal segments", m = 9).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.integrate import quad

from mothfit.mdp.grid import N_ACTIONS, N_HEADINGS
from mothfit.mdp.kernel import MOVE_DX, MOVE_DY, transition_kernel

DW = math.radians(5.0)
FOV = (-math.pi / 2, math.pi / 2)
EDGES = np.sort(np.concatenate([-np.logspace(-3, math.log10(math.pi / 2), 10),
                                np.logspace(-3, math.log10(math.pi / 2), 10)]))
# the paper: a field of view of range pi/2 centred on the heading, 2m + 1 = 19 equal segments
PAPER_FOV = (-math.pi / 4, math.pi / 4)
PAPER_EDGES = np.array([-math.pi / 4 + j * (math.pi / 2) / 19 for j in range(20)])
GEOMETRY = {"code": (FOV, EDGES), "paper": (PAPER_FOV, PAPER_EDGES)}


def seen_union(trees, px, py, w, fog, fov=FOV):
    """Union of the seen tree intervals relative to heading w; None when inside a tree.

    ``trees`` is an (n, 3) array of x, y, r; distances are computed for all trees at once,
    the rest is a loop over the trees within the fog.
    """
    d_all = np.hypot(trees[:, 0] - px, trees[:, 1] - py)
    intervals = []
    for t in np.flatnonzero(d_all < fog):
        tx, ty, r = trees[t]
        d = d_all[t]
        if d <= r:
            return None
        if not d < r / math.sin(DW / 20):
            continue
        b = math.atan2(ty - py, tx - px) - w
        b = (b + math.pi) % (2 * math.pi) - math.pi  # bearing in [w - pi, w + pi)
        h = math.asin(r / d)
        lo, hi = b - h, b + h
        if hi < fov[0] or lo > fov[1]:  # does not meet the field of view
            continue
        intervals.append((lo, hi))
    intervals.sort()
    union = []
    for lo, hi in intervals:
        if union and lo <= union[-1][1]:
            union[-1][1] = max(union[-1][1], hi)
        else:
            union.append([lo, hi])
    return union


def covered(union, a, b):
    """Covered fraction of [a, b] (relative angles)."""
    if union is None:
        return 1.0
    s = sum(max(0.0, min(hi, b) - max(lo, a)) for lo, hi in union)
    return min(s / (b - a), 1.0)


def osd(trees, px, py, k, fog, geometry="code"):
    fov, edges = GEOMETRY[geometry]
    w = math.radians(5.0 * k)
    u = seen_union(trees, px, py, w, fog, fov)
    return np.array([covered(u, edges[j], edges[j + 1]) for j in range(N_ACTIONS)])


def view(trees, px, py, k, fog):
    w = math.radians(5.0 * k)
    u = seen_union(trees, px, py, w, fog)
    return np.array([covered(u, -math.pi / 2 + b * DW, -math.pi / 2 + (b + 1) * DW)
                     for b in range(36)])


def optical_flow(trees, grid, cx, cy, k, fog, wrap=False):
    """OF(x, u) for all u: sum over next states of P(x'|x,u) ||view(x') - view(x)||."""
    P = transition_kernel()
    v0 = view(trees, grid.centre_x(cx), grid.centre_y(cy), k, fog)
    out = np.zeros(N_ACTIONS)
    for d in range(4):
        nx, ny = cx + MOVE_DX[d], cy + MOVE_DY[d]
        if wrap:
            nx, ny = nx % grid.n_x, ny % grid.n_y
        for kp in range(N_HEADINGS):
            p = P[k, :, d, kp]
            if not p.any():
                continue
            v1 = view(trees, grid.centre_x(nx), grid.centre_y(ny), kp, fog)
            out += p * float(np.sqrt(np.sum((v1 - v0) ** 2)))
    return out


def next_osd_straight(trees, grid, cx, cy, k, fog, geometry="paper"):
    """Expected OSD after one step of the middle (straight) action."""
    P = transition_kernel()
    out = np.zeros(N_ACTIONS)
    for d in range(4):
        for kp in range(N_HEADINGS):
            p = P[k, N_ACTIONS // 2, d, kp]
            if p > 0:
                out += p * osd(trees, grid.centre_x(cx + MOVE_DX[d]), grid.centre_y(cy + MOVE_DY[d]), kp, fog,
                               geometry)
    return out


@lru_cache(maxsize=None)
def energy(profile):
    f = {"Energy(linear)": lambda a: abs(a) / (math.pi / 2),
         "Energy(logistic)": lambda a: 2 * (1 / (1 + math.exp(-3 * abs(a) / (math.pi / 2))) - 0.5),
         "Energy": lambda a: math.exp(-a * a / (math.pi / 3) ** 2)}[profile]
    return np.array([quad(f, EDGES[j], EDGES[j + 1], points=[0.0] if EDGES[j] < 0 < EDGES[j + 1] else None,
                          epsabs=1e-14, epsrel=1e-13)[0] / (EDGES[j + 1] - EDGES[j])
                     for j in range(N_ACTIONS)])


def features(forest, grid, cx, cy, k, prev, fog, names, wrap=False):
    """Raw features (19, p) of one state, from the definitions."""
    trees = forest[["x", "y", "r"]].to_numpy(dtype=float)
    px, py = float(grid.centre_x(cx)), float(grid.centre_y(cy))
    V = osd(trees, px, py, k, fog)
    Vp = osd(trees, px, py, k, fog, "paper") if any("[paper]" in n or n == "OF(Eq4)" for n in names) else None
    cols = []
    for name in names:
        if name == "OSD":
            cols.append(V)
        elif name.startswith("OSD("):
            cols.append((V > float(name[4:-1])).astype(float))
        elif name == "OSD[paper]":
            cols.append(Vp)
        elif name.startswith("OSD[paper]("):
            cols.append((Vp > float(name[11:-1])).astype(float))
        elif name == "OF":
            cols.append(optical_flow(trees, grid, cx, cy, k, fog, wrap))
        elif name == "OF(Eq4)":  # on the paper's segments, as the paper's V_k
            Vn = next_osd_straight(trees, grid, cx, cy, k, fog, "paper")
            s = np.zeros(N_ACTIONS)
            for u in range(N_ACTIONS - 1):
                den = Vp[u + 1] - Vp[u]
                s[u] = (Vp[u] - Vn[u]) / den if abs(den) > 1e-9 else 0.0
            s[-1] = s[-2]
            cols.append(s)
        elif name == "History":
            cols.append(np.abs(np.arange(N_ACTIONS) - prev).astype(float))
        else:
            cols.append(energy(name))
    return np.stack(cols, axis=1)
