"""Evaluating a policy exactly: the reduced Markov chain over cells of paper Eq. (11).

The state (x, y, w) of the MDP is reduced to the cell (x, y) by averaging over headings and
previous actions (paper Eq. 11, ``reference-conventions.md`` section 9)::

    P(d | c) = 1/8 sum_{w in W8} sum_{u'} f_sym(u') sum_u mu(u | c, w, u'; theta) P(d | w, u)   (11)

where W8 are the heading bins 0, 9, ..., 63 (every 9th bin), f_sym = (f + reverse(f)) / 2
the symmetrized empirical action frequencies (f from the samples' ``action`` column), mu the
Boltzmann policy of Eq. (2) and P(d | w, u) = sum_{w'} P[w, u, d, w'] the kernel's move
probabilities (``mothfit.kernel``).  The move d in (E, N, W, S) goes to the neighbour cell
with a periodic boundary.  The chain is a ``scipy.sparse`` CSR matrix T of n_cells x n_cells
with 4 entries per row, cells numbered ``c = cell_x * n_y + cell_y``.

The expected average reward of Eq. (3) is ``R . pi`` with pi the stationary distribution
(``R`` the reward map of ``mothfit.reward``: the reward collected in the cell moved into).

Two ways to get pi, reported side by side:

* exact (:func:`stationary_distribution`): a sparse direct LU solve (SuperLU, minimum-degree
  ordering on A + A') of ``(T' - I) pi = 0`` with pi_0 fixed, then normalized; the residual
  ``||pi T - pi||_1`` is returned with it (about 1e-16 on the experimental forest).  A power
  method would need on the order of the chain's mixing time (tens of thousands of steps on a
  600 x 600 torus) and never converges for periodic chains (even-sized artificial forests
  make the 4-neighbour walk bipartite); the direct solve has neither problem.
* published (:func:`damped_iteration`): 1000 steps of ``p <- 0.01 p + 0.99 T'p`` from the
  empirical occupancy mixed with 1% uniform (experimental forest) or from uniform
  (artificial forests).  It need not reach stationarity.

Features.  The policy's scores come from the state-space feature table of
``mothfit.features`` (arrays ``osd``, ``of`` of shape (n_x, n_y, n_headings, 19) at fog 6.6)
and the action-only features (History = |u - u'|, Energy(u)).  :class:`PolicyFeatures`
compiles a list of feature names into the small codes the numba loops read, and checks them
against ``table.features`` on random states, so a name the loops cannot compute exactly is
refused rather than silently mis-evaluated.  Only the standardization's scales matter:
shifts are common to all actions and cancel in the softmax and in psi.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field

import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from ._io import InputError
from .grid import FOG_SIM, Grid, N_ACTIONS, N_HEADINGS
from .kernel import MOVE_DX, MOVE_DY, transition_kernel

__all__ = [
    "EVAL_HEADING_STEP",
    "DAMPING",
    "N_DAMPED",
    "UNIFORM_MIX",
    "FOG_EVAL",
    "KIND_OSD",
    "KIND_OSD_THRESHOLD",
    "KIND_OF",
    "KIND_HISTORY",
    "KIND_ENERGY",
    "PolicyFeatures",
    "eval_headings",
    "action_frequencies",
    "empirical_occupancy",
    "reduced_chain",
    "stationary_distribution",
    "damped_iteration",
    "Evaluation",
    "evaluate_policy",
    "full_chain",
    "full_chain_average_reward",
]

#: Heading bins of Eq. (11): every 9th bin (0, 9, ..., 63; the code's 1, 10, ..., 64).
EVAL_HEADING_STEP: int = 9
#: Weight kept on p in the published damped iteration p <- 0.01 p + 0.99 T'p.
DAMPING: float = 0.01
#: Steps of the published damped iteration.
N_DAMPED: int = 1000
#: Uniform share mixed into the empirical occupancy that starts the damped iteration.
UNIFORM_MIX: float = 0.01
#: Fog distance F (m) used for every evaluation (``grid.FOG_SIM``, the paper's 6.6).
FOG_EVAL: float = FOG_SIM

#: Feature codes of the compiled loops.
KIND_OSD, KIND_OSD_THRESHOLD, KIND_OF, KIND_HISTORY, KIND_ENERGY = range(5)
_THRESHOLD = re.compile(r"^OSD\(([0-9.eE+-]+)\)$")


def eval_headings(step: int = EVAL_HEADING_STEP) -> np.ndarray:
    """Heading bins averaged over in Eq. (11): ``0, step, 2 step, ...`` below 72."""
    return np.arange(0, N_HEADINGS, step, dtype=np.int64)


# --------------------------------------------------------------------------------------------
# compiled features


def _affine_of(standardization, p: int) -> tuple[np.ndarray, np.ndarray]:
    """Shift and scale of an affine per-feature standardization, read through ``apply``."""
    z0 = np.asarray(standardization.apply(np.zeros((1, 1, p))), dtype=float).reshape(p)
    z1 = np.asarray(standardization.apply(np.ones((1, 1, p))), dtype=float).reshape(p)
    z2 = np.asarray(standardization.apply(np.full((1, 1, p), 2.0)), dtype=float).reshape(p)
    inv = z1 - z0
    if not (np.isfinite(inv).all() and (inv > 0).all()):
        raise InputError(f"standardization: scales must be finite and > 0 (1/scale = {inv.tolist()})")
    if not np.allclose(z2 - z1, inv, rtol=1e-9, atol=1e-12):
        raise InputError("standardization: apply() is not affine per feature")
    scale = 1.0 / inv
    return -z0 * scale, scale


@dataclass(frozen=True)
class PolicyFeatures:
    """Feature names compiled for the numba loops, bound to one state-space table.

    Attributes
    ----------
    names : tuple of str
        Feature names in theta's order.
    kinds : ndarray of int64, shape (p,)
        ``KIND_*`` code of each feature.
    thresholds : ndarray of float, shape (p,)
        t of an ``OSD(t)`` feature (``[V > t]``), else 0.
    shift, scale : ndarray of float, shape (p,)
        The standardization ``(raw - shift) / scale``.
    energy : ndarray of float, shape (19,)
        Raw Energy(u) (read from the table; it depends on the action only).
    osd, of : ndarray of float32, shape (n_x, n_y, n_h, 19)
        The table's arrays (not copied).
    heading_index : ndarray of int64, shape (72,)
        Index into the table's heading axis of each heading bin; -1 if not computed.
    grid : Grid
    """

    names: tuple
    kinds: np.ndarray
    thresholds: np.ndarray
    shift: np.ndarray
    scale: np.ndarray
    energy: np.ndarray
    osd: np.ndarray = field(repr=False)
    of: np.ndarray = field(repr=False)
    heading_index: np.ndarray = field(repr=False)
    grid: Grid

    SUPPORTED = ("OSD", "OSD(t)", "OF", "History", "Energy")

    @property
    def p(self) -> int:
        return len(self.names)

    @staticmethod
    def check_names(names, src: str = "theta") -> tuple[list, list]:
        """Feature codes and thresholds of ``names``; InputError for a name not supported."""
        names = tuple(str(n) for n in names)
        if not names:
            raise InputError(f"{src}: no features")
        kinds, thr = [], []
        for n in names:
            m = _THRESHOLD.match(n)
            if n == "OSD":
                kinds.append(KIND_OSD); thr.append(0.0)
            elif m:
                kinds.append(KIND_OSD_THRESHOLD); thr.append(float(m.group(1)))
            elif n == "OF":
                kinds.append(KIND_OF); thr.append(0.0)
            elif n == "History":
                kinds.append(KIND_HISTORY); thr.append(0.0)
            elif n == "Energy":
                kinds.append(KIND_ENERGY); thr.append(0.0)
            else:
                raise InputError(
                    f"{src}: feature {n!r} cannot be computed by the refiner; supported: "
                    f"{', '.join(PolicyFeatures.SUPPORTED)}"
                )
        return kinds, thr

    @classmethod
    def compile(cls, table, names, standardization, grid: Grid | None = None,
                check_states: int = 64, seed: int = 0) -> "PolicyFeatures":
        """Compile ``names`` against ``table`` and check them on random states.

        Parameters
        ----------
        table : StateSpaceTable
            ``mothfit.features.state_space_table(...)`` (attributes ``osd``, ``of``,
            ``headings``, method ``features(names, cell_x, cell_y, heading_bin, prev_action)``).
        names : sequence of str
        standardization : Standardization
            Affine per feature, read through ``apply``.
        grid : Grid, optional
            Defaults to ``table.grid``.
        check_states : int
            Random states at which the compiled features must equal ``table.features``.

        Raises
        ------
        InputError
            A name the loops cannot compute, a standardization that does not match the
            names, or compiled features that disagree with the feature library.
        """
        names = tuple(str(n) for n in names)
        kinds, thr = cls.check_names(names)
        std_names = getattr(standardization, "names", None)
        if std_names is not None and tuple(std_names) != names:
            raise InputError(
                f"standardization is for features {list(std_names)}, theta for {list(names)}"
            )
        shift, scale = _affine_of(standardization, len(names))
        grid = table.grid if grid is None else grid
        osd = np.asarray(table.osd)
        of = np.asarray(table.of)
        if osd.shape != of.shape or osd.shape[:2] != grid.shape or osd.shape[3] != N_ACTIONS:
            raise InputError(
                f"feature table shape {osd.shape} does not match grid {grid.shape} x headings x 19"
            )
        headings = (np.arange(N_HEADINGS) if table.headings is None
                    else np.asarray(table.headings, dtype=np.int64).ravel())
        if headings.size != osd.shape[2]:
            raise InputError("feature table: len(headings) differs from its heading axis")
        hidx = np.full(N_HEADINGS, -1, dtype=np.int64)
        hidx[headings] = np.arange(headings.size)
        e = np.asarray(table.features(("Energy",), np.array([0]), np.array([0]), headings[:1],
                                      np.array([0])), dtype=float).reshape(N_ACTIONS)
        pf = cls(names, np.array(kinds, dtype=np.int64), np.array(thr), shift, scale, e, osd, of,
                 hidx, grid)
        if check_states:
            pf._check(table, check_states, seed)
        return pf

    def raw(self, cell_x, cell_y, heading_bin, prev_action) -> np.ndarray:
        """Raw features (n, 19, p) computed the way the compiled loops do (numpy)."""
        cx, cy = np.asarray(cell_x), np.asarray(cell_y)
        hi = self.heading_index[np.asarray(heading_bin)]
        if (hi < 0).any():
            raise InputError("heading bin not in the feature table")
        up = np.asarray(prev_action)
        u = np.arange(N_ACTIONS)
        out = np.empty((cx.size, N_ACTIONS, self.p))
        for f, (k, t) in enumerate(zip(self.kinds, self.thresholds)):
            if k == KIND_OSD:
                out[:, :, f] = self.osd[cx, cy, hi]
            elif k == KIND_OSD_THRESHOLD:
                out[:, :, f] = self.osd[cx, cy, hi] > t
            elif k == KIND_OF:
                out[:, :, f] = self.of[cx, cy, hi]
            elif k == KIND_HISTORY:
                out[:, :, f] = np.abs(u[None, :] - up[:, None])
            else:
                out[:, :, f] = self.energy[None, :]
        return out

    def _check(self, table, n: int, seed: int) -> None:
        rng = np.random.default_rng(seed)
        cx = rng.integers(0, self.grid.n_x, n)
        cy = rng.integers(0, self.grid.n_y, n)
        hs = np.flatnonzero(self.heading_index >= 0)
        h = hs[rng.integers(0, hs.size, n)]
        up = rng.integers(0, N_ACTIONS, n)
        ref = np.asarray(table.features(self.names, cx, cy, h, up), dtype=float)
        mine = self.raw(cx, cy, h, up)
        bad = ~np.isclose(mine, ref, rtol=1e-5, atol=1e-6).all(axis=(0, 1))
        if bad.any():
            raise InputError(
                "features " + ", ".join(np.array(self.names)[bad])
                + " differ between the refiner's compiled form and mothfit.features"
            )

    def coef(self, theta) -> np.ndarray:
        """theta / scale: the weights of the raw features in the scores."""
        theta = np.asarray(theta, dtype=float).ravel()
        if theta.size != self.p:
            raise InputError(f"theta has {theta.size} entries, features {self.p}")
        return theta / self.scale


@numba.njit(cache=True, nogil=True, inline="always")
def _raw_feature(kind, thr, osd_v, of_v, u, up, energy):
    if kind == 0:
        return osd_v
    if kind == 1:
        return 1.0 if osd_v > thr else 0.0
    if kind == 2:
        return of_v
    if kind == 3:
        return abs(u - up)
    return energy[u]


@numba.njit(cache=True, nogil=True, parallel=True)
def _move_probabilities(osd, of, hidx, headings, kinds, thr, coef, energy, weights, H, G, K, out):
    """P(d | c) of Eq. (11) for every cell; out has shape (n_x * n_y, 4).

    The score of action u after u' is ``base[u] + H[u', u]`` (H: the History terms), so
    ``exp(score) = E[u] G[u', u]`` with E = exp(base - max base), G = exp(H - row max):
    19 exponentials per (cell, heading) instead of 361.  Where the factored normalizer
    underflows (score ranges past ~700) the log-sum-exp form is used instead.
    """
    n_x, n_y = osd.shape[0], osd.shape[1]
    n_a = osd.shape[3]
    p = kinds.shape[0]
    nh = headings.shape[0]
    for c in numba.prange(n_x * n_y):
        cx = c // n_y
        cy = c - cx * n_y
        base = np.zeros(n_a)
        E = np.empty(n_a)
        s = np.empty(n_a)
        mbar = np.empty(n_a)
        acc = np.zeros(4)
        for i in range(nh):
            h = hidx[headings[i]]
            m = -np.inf
            for u in range(n_a):  # the part of the score that does not depend on u'
                b = 0.0
                for f in range(p):
                    if kinds[f] != 3:
                        b += coef[f] * _raw_feature(kinds[f], thr[f], osd[cx, cy, h, u],
                                                    of[cx, cy, h, u], u, 0, energy)
                base[u] = b
                if b > m:
                    m = b
                mbar[u] = 0.0
            for u in range(n_a):
                E[u] = np.exp(base[u] - m)
            for up in range(n_a):
                w = weights[up]
                if w == 0.0:
                    continue
                z = 0.0
                for u in range(n_a):
                    s[u] = E[u] * G[up, u]
                    z += s[u]
                if not z > 1e-200:  # underflow: exact log-sum-exp
                    mm = -np.inf
                    for u in range(n_a):
                        s[u] = base[u] + H[up, u]
                        if s[u] > mm:
                            mm = s[u]
                    z = 0.0
                    for u in range(n_a):
                        s[u] = np.exp(s[u] - mm)
                        z += s[u]
                for u in range(n_a):
                    mbar[u] += w * s[u] / z
            for u in range(n_a):
                for d in range(4):
                    acc[d] += mbar[u] * K[i, u, d]
        tot = acc[0] + acc[1] + acc[2] + acc[3]
        for d in range(4):
            out[c, d] = acc[d] / tot


def _history_terms(pf: "PolicyFeatures", coef: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """H[u', u] = sum over History features of coef |u - u'|, and G = exp(H - row max)."""
    u = np.arange(N_ACTIONS)
    dist = np.abs(u[None, :] - u[:, None]).astype(float)
    H = dist * coef[pf.kinds == KIND_HISTORY].sum()
    G = np.exp(H - H.max(axis=1, keepdims=True))
    return H, G


# --------------------------------------------------------------------------------------------
# empirical inputs


def action_frequencies(actions, symmetric: bool = True) -> np.ndarray:
    """Empirical action frequencies f (19,), symmetrized ``(f + reverse(f)) / 2`` (section 9).

    Parameters
    ----------
    actions : array_like of int
        The samples' ``action`` column (0..18).
    symmetric : bool
        Return the symmetrized frequencies (the default, as Eq. 11 uses them).
    """
    a = np.asarray(actions).ravel()
    if a.size == 0:
        raise InputError("action_frequencies: no actions")
    if a.min() < 0 or a.max() >= N_ACTIONS:
        raise InputError(f"action_frequencies: actions must lie in 0..{N_ACTIONS - 1}")
    f = np.bincount(a.astype(np.int64), minlength=N_ACTIONS) / a.size
    return (f + f[::-1]) / 2.0 if symmetric else f


def empirical_occupancy(cell_x, cell_y, grid: Grid) -> np.ndarray:
    """Fraction of samples in each cell, flattened as ``cell_x * n_y + cell_y``."""
    c = np.asarray(cell_x, dtype=np.int64) * grid.n_y + np.asarray(cell_y, dtype=np.int64)
    if c.size == 0:
        raise InputError("empirical_occupancy: no samples")
    return np.bincount(c, minlength=grid.n_cells) / c.size


# --------------------------------------------------------------------------------------------
# the chain


def _neighbours(grid: Grid) -> np.ndarray:
    c = np.arange(grid.n_cells)
    cx, cy = np.divmod(c, grid.n_y)
    return ((cx[:, None] + MOVE_DX) % grid.n_x) * grid.n_y + (cy[:, None] + MOVE_DY) % grid.n_y


def reduced_chain(pf: PolicyFeatures, theta, weights, kernel: np.ndarray | None = None,
                  headings: np.ndarray | None = None) -> sp.csr_matrix:
    """The transition matrix of the reduced chain over cells, Eq. (11).

    Parameters
    ----------
    pf : PolicyFeatures
        Features bound to the table (which must hold ``headings``).
    theta : array_like of shape (p,)
    weights : array_like of shape (19,)
        Distribution of the previous action (the symmetrized empirical frequencies).
    kernel : ndarray, optional
        ``transition_kernel()`` by default.
    headings : ndarray of int, optional
        Heading bins averaged over; :func:`eval_headings` by default.

    Returns
    -------
    scipy.sparse.csr_matrix of shape (n_cells, n_cells)
        Row-stochastic, 4 stored entries per row (E, N, W, S neighbours, periodic).
    """
    P = transition_kernel() if kernel is None else kernel
    hs = eval_headings() if headings is None else np.asarray(headings, dtype=np.int64)
    if (pf.heading_index[hs] < 0).any():
        raise InputError(f"feature table lacks some of the heading bins {hs.tolist()}")
    w = np.asarray(weights, dtype=float).ravel()
    if w.size != N_ACTIONS or (w < 0).any() or not np.isclose(w.sum(), 1.0):
        raise InputError("weights must be 19 non-negative numbers summing to one")
    K = np.ascontiguousarray(P[hs].sum(axis=3))  # (n_h, 19, 4): P(d | w, u)
    g = pf.grid
    out = np.empty((g.n_cells, 4))
    coef = pf.coef(theta)
    H, G = _history_terms(pf, coef)
    _move_probabilities(pf.osd, pf.of, pf.heading_index, hs, pf.kinds, pf.thresholds,
                        coef, pf.energy, w, H, G, K, out)
    n = g.n_cells
    return sp.csr_matrix((out.ravel(), _neighbours(g).ravel(), np.arange(0, 4 * n + 1, 4)),
                         shape=(n, n))


def stationary_distribution(T: sp.spmatrix) -> tuple[np.ndarray, float]:
    """Exact stationary distribution pi = pi T of an irreducible chain (sparse direct solve).

    Solves ``(T' - I) pi = 0`` with pi_0 = 1 by removing the first equation and unknown
    (SuperLU, ``MMD_AT_PLUS_A`` ordering), then normalizes.

    Returns
    -------
    pi : ndarray of shape (n,)
        Sums to one.
    residual : float
        ``||pi T - pi||_1``.
    """
    n = T.shape[0]
    if n == 1:
        return np.ones(1), 0.0
    A = (sp.csr_matrix(T).T - sp.identity(n, format="csr")).tocsc()
    B = A[1:, 1:].tocsc()
    rhs = -A[1:, 0].toarray().ravel()
    lu = sla.splu(B, permc_spec="MMD_AT_PLUS_A")
    x = lu.solve(rhs)
    pi = np.concatenate([[1.0], x])
    pi = np.maximum(pi, 0.0)
    pi /= pi.sum()
    residual = float(np.abs(T.T @ pi - pi).sum())
    return pi, residual


def damped_iteration(T: sp.spmatrix, p0, n_steps: int = N_DAMPED, damping: float = DAMPING) -> np.ndarray:
    """The published iteration ``p <- damping p + (1 - damping) T'p`` for ``n_steps`` steps."""
    p = np.asarray(p0, dtype=float).copy()
    TT = sp.csr_matrix(T).T.tocsr()
    for _ in range(int(n_steps)):  # 1000 sparse products; each is vectorized
        p = damping * p + (1.0 - damping) * (TT @ p)
    return p


@dataclass(frozen=True)
class Evaluation:
    """The evaluation of one policy.

    Attributes
    ----------
    exact : float
        ``R . pi`` with the exact stationary distribution.
    damped : float
        ``R . p`` after the published damped iteration.
    pi, p_damped : ndarray of shape (n_x, n_y)
    residual : float
        ``||pi T - pi||_1``.
    seconds : dict
        Wall-clock seconds of the chain, the solve and the damped iteration.
    """

    exact: float
    damped: float
    pi: np.ndarray = field(repr=False)
    p_damped: np.ndarray = field(repr=False)
    residual: float
    seconds: dict

    def to_dict(self) -> dict:
        return {"exact": self.exact, "damped": self.damped, "residual": self.residual,
                "seconds": self.seconds}


def evaluate_policy(pf: PolicyFeatures, theta, reward: np.ndarray, weights,
                    start: np.ndarray | None = None, kernel: np.ndarray | None = None,
                    damped: bool = True) -> Evaluation:
    """Exact and published expected average reward of a policy (Eqs. 3 and 11).

    Parameters
    ----------
    pf : PolicyFeatures
    theta : array_like of shape (p,)
    reward : ndarray of shape (n_x, n_y)
        One-step reward map (``mothfit.reward.reward_map``).
    weights : array_like of shape (19,)
        Previous-action distribution (:func:`action_frequencies`).
    start : ndarray of shape (n_x, n_y) or (n_cells,), optional
        Start of the damped iteration: the empirical occupancy, mixed here with 1% uniform;
        uniform if omitted (artificial forests).
    kernel : ndarray, optional
    damped : bool
        Also run the published damped iteration.
    """
    g = pf.grid
    R = np.asarray(reward, dtype=float)
    if R.shape != g.shape:
        raise InputError(f"reward map shape {R.shape} differs from the grid {g.shape}")
    t0 = time.perf_counter()
    T = reduced_chain(pf, theta, weights, kernel)
    t1 = time.perf_counter()
    pi, res = stationary_distribution(T)
    t2 = time.perf_counter()
    r = R.ravel()
    uniform = np.full(g.n_cells, 1.0 / g.n_cells)
    if start is None:
        p0 = uniform
    else:
        occ = np.asarray(start, dtype=float).ravel()
        p0 = (1.0 - UNIFORM_MIX) * occ / occ.sum() + UNIFORM_MIX * uniform
    pd_ = damped_iteration(T, p0) if damped else np.full(g.n_cells, np.nan)
    t3 = time.perf_counter()
    return Evaluation(float(r @ pi), float(r @ pd_), pi.reshape(g.shape), pd_.reshape(g.shape),
                      res, {"chain": t1 - t0, "stationary": t2 - t1, "damped": t3 - t2})


# --------------------------------------------------------------------------------------------
# the full chain (small grids): the MDP that Algorithm 1 actually optimizes


def _full_policy(pf: PolicyFeatures, theta) -> np.ndarray:
    """mu(u | c, h, u') of Eq. (2) for every state, shape (n_cells, 72, 19, 19) (u' then u)."""
    g = pf.grid
    if (pf.heading_index < 0).any():
        raise InputError("the full chain needs a feature table over all 72 heading bins")
    coef = pf.coef(theta)
    c = np.arange(g.n_cells)
    cx, cy = np.divmod(c, g.n_y)
    out = np.empty((g.n_cells, N_HEADINGS, N_ACTIONS, N_ACTIONS))
    for h in range(N_HEADINGS):  # 72 headings, each vectorized over cells and u'
        for up in range(N_ACTIONS):
            raw = pf.raw(cx, cy, np.full(c.size, h), np.full(c.size, up))
            s = raw @ coef
            s -= s.max(axis=1, keepdims=True)
            e = np.exp(s)
            out[:, h, up] = e / e.sum(axis=1, keepdims=True)
    return out


def full_chain(pf: PolicyFeatures, theta, kernel: np.ndarray | None = None) -> sp.csr_matrix:
    """The MDP's chain over states (cell, heading, previous action) under mu_theta.

    State index ``(c * 72 + h) * 19 + u'``.  From (c, h, u') the agent draws u from mu, then
    (d, h') from the kernel, and moves to (c + d, h', u).  For small grids only (the matrix
    has about 210 entries per row).
    """
    P = transition_kernel() if kernel is None else kernel
    g = pf.grid
    mu = _full_policy(pf, theta)  # (C, H, U', U)
    nbr = _neighbours(g)  # (C, 4)
    kk, jj, dd, kn = np.nonzero(P)  # kernel support: (h, u, d, h')
    pv = P[kk, jj, dd, kn]
    C = g.n_cells
    n = C * N_HEADINGS * N_ACTIONS
    # for each cell c, prev action u' and kernel entry e: prob mu[c, h_e, u', u_e] * P_e
    cc = np.arange(C)[:, None, None]
    upp = np.arange(N_ACTIONS)[None, :, None]
    rows = (cc * N_HEADINGS + kk[None, None, :]) * N_ACTIONS + upp
    cols = (nbr[:, dd][:, None, :] * N_HEADINGS + kn[None, None, :]) * N_ACTIONS + jj[None, None, :]
    vals = mu[cc, kk[None, None, :], upp, jj[None, None, :]] * pv[None, None, :]
    T = sp.csr_matrix((vals.ravel(), (rows.ravel(), np.broadcast_to(cols, rows.shape).ravel())),
                      shape=(n, n))
    return T


def full_chain_average_reward(pf: PolicyFeatures, theta, reward: np.ndarray,
                              kernel: np.ndarray | None = None, tol: float = 1e-13,
                              max_iter: int = 20000) -> tuple[float, np.ndarray, dict]:
    """Exact average reward of the full MDP (small grids), for tests of Algorithm 1.

    The stationary distribution of :func:`full_chain` is found by GMRES on the nonsingular
    system ``(I - T' + u 1') pi = u`` (u uniform), whose solution is the stationary
    distribution of an irreducible chain, to the stated tolerance on ``||pi T - pi||_1``;
    a lazy power iteration finishes it if GMRES stalls.

    Returns
    -------
    (average reward, pi of shape (n_cells, 72, 19), info)
    """
    g = pf.grid
    T = full_chain(pf, theta, kernel)
    n = T.shape[0]
    TT = T.T.tocsr()
    u = np.full(n, 1.0 / n)
    op = sla.LinearOperator((n, n), matvec=lambda x: x - TT @ x + u * x.sum(), dtype=float)
    x, info = sla.gmres(op, u, x0=u.copy(), rtol=1e-14, atol=0.0, restart=200, maxiter=50)
    pi = np.maximum(x, 0.0)
    pi /= pi.sum()
    it = 0
    res = float(np.abs(TT @ pi - pi).sum())
    while res > tol and it < max_iter:  # lazy power iteration (aperiodic, same pi)
        pi = 0.5 * (pi + TT @ pi)
        it += 1
        if it % 50 == 0:
            res = float(np.abs(TT @ pi - pi).sum())
    res = float(np.abs(TT @ pi - pi).sum())
    R = np.asarray(reward, dtype=float).ravel()
    r_state = np.repeat(R, N_HEADINGS * N_ACTIONS)
    return float(r_state @ pi), pi.reshape(g.n_cells, N_HEADINGS, N_ACTIONS), \
        {"residual": res, "gmres_info": int(info), "power_steps": it}
