"""The compiled features of a policy: the scores of the Boltzmann policy mu of Eq. (2).

The policy mu(u | x; theta) = exp(theta' phi(x, u)) / sum_v exp(theta' phi(x, v)) of paper
Eq. (2) scores each action by its features phi: OSD and OF read from the state-space
feature table of ``mothfit.features`` (arrays ``osd``, ``of`` of shape
(n_x, n_y, n_headings, 19) at fog 6.6), and the action-only features History = |u - u'|
and Energy(u).  :class:`PolicyFeatures` compiles a list of feature names into the small
codes (``KIND_*``) that the numba loops of the reduced chain (``mothfit.evaluate.chain``, Eq. 11)
and of the actor-critic (``mothfit.refine.actor_critic``, Algorithm 1) read through
:func:`raw_feature`, and checks them against ``table.features`` on random states, so a
name the loops cannot compute exactly is refused rather than silently mis-evaluated.

Only the standardization's scales matter: shifts are common to all actions and cancel in
the softmax of Eq. (2) and in psi of Eq. (8), so the scores are ``(theta / scale) . raw``
(:meth:`PolicyFeatures.coef`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numba
import numpy as np

from ..core.errors import InputError
from ..core.reporting import announce_compiling
from ..mdp.grid import N_ACTIONS, N_HEADINGS, Grid

announce_compiling()  # one line on stderr when the kernels below compile (once per install)

__all__ = [
    "KIND_OSD",
    "KIND_OSD_THRESHOLD",
    "KIND_OF",
    "KIND_HISTORY",
    "KIND_ENERGY",
    "PolicyFeatures",
    "raw_feature",
    "history_terms",
    "score_terms",
    "linear_base",
    "policy_row",
    "heading_base",
    "draw",
]

#: Feature codes of the compiled loops.
KIND_OSD, KIND_OSD_THRESHOLD, KIND_OF, KIND_HISTORY, KIND_ENERGY = range(5)
_THRESHOLD = re.compile(r"^OSD\(([0-9.eE+-]+)\)$")


def _affine_of(standardization, p: int) -> tuple[np.ndarray, np.ndarray]:
    """Shift and scale of an affine per-feature standardization, read through ``apply``."""
    z0 = np.asarray(standardization.apply(np.zeros((1, 1, p))), dtype=float).reshape(p)
    z1 = np.asarray(standardization.apply(np.ones((1, 1, p))), dtype=float).reshape(p)
    z2 = np.asarray(standardization.apply(np.full((1, 1, p), 2.0)), dtype=float).reshape(p)
    inv = z1 - z0
    if not (np.isfinite(inv).all() and (inv > 0).all()):
        raise InputError(f"the standardization's scales must be finite and > 0 (1/scale = {inv.tolist()})")
    if not np.allclose(z2 - z1, inv, rtol=1e-9, atol=1e-12):
        raise InputError("the standardization is not affine per feature")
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
def raw_feature(kind, thr, osd_v, of_v, u, up, energy):
    """The raw value of one feature for action ``u`` after ``up`` = u': by its kind (``KIND_*``),
    the OSD value V, [V > ``thr``], the optic flow, History |u - u'| or Energy(u)."""
    if kind == 0:
        return osd_v
    if kind == 1:
        return 1.0 if osd_v > thr else 0.0
    if kind == 2:
        return of_v
    if kind == 3:
        return abs(u - up)
    return energy[u]



def history_terms(pf: "PolicyFeatures", coef: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """H[u', u] = sum over History features of coef |u - u'|, and G = exp(H - row max)."""
    u = np.arange(N_ACTIONS)
    dist = np.abs(u[None, :] - u[:, None]).astype(float)
    H = dist * coef[pf.kinds == KIND_HISTORY].sum()
    G = np.exp(H - H.max(axis=1, keepdims=True))
    return H, G


def score_terms(pf: "PolicyFeatures", coef: np.ndarray) -> tuple:
    """The score of Eq. (2) without History, grouped by kind for a compiled loop over actions:
    ``score[u] = energy_score[u] + lin[0] osd + lin[1] of + sum_k step_coef[k] [osd > step_thr[k]]``
    (:func:`linear_base`), and ``term[f]``: which of the per-kind sums of a derivative pass
    (``mothfit.evaluate.gradient_kernels``) is feature f's (0 OSD, 1 OF, 2 Energy, 3 History, 4 + k the
    k-th threshold).
    """
    kinds, coef = np.asarray(pf.kinds), np.asarray(coef, dtype=float)
    lin = np.array([coef[kinds == KIND_OSD].sum(), coef[kinds == KIND_OF].sum()])
    energy_score = coef[kinds == KIND_ENERGY].sum() * np.asarray(pf.energy, dtype=float)
    steps = np.flatnonzero(kinds == KIND_OSD_THRESHOLD)
    term = np.select([kinds == KIND_OSD, kinds == KIND_OF, kinds == KIND_ENERGY, kinds == KIND_HISTORY],
                     [0, 1, 2, 3], 0).astype(np.int64)
    term[steps] = 4 + np.arange(steps.size)
    return (lin, np.ascontiguousarray(pf.thresholds[steps], dtype=float), np.ascontiguousarray(coef[steps]),
            energy_score, term)


@numba.njit(cache=True, inline="always")
def linear_base(osd, of, cx, cy, h, lin, step_thr, step_coef, energy_score, base, E):
    """For cell (cx, cy) and heading bin h: the score base[u] of every feature but History from
    the grouped terms of :func:`score_terms` (no branch on the feature kinds), and
    E[u] = exp(base[u] - max_u base)."""
    m = -np.inf
    for u in range(base.shape[0]):
        o = osd[cx, cy, h, u]
        b = energy_score[u] + lin[0] * o + lin[1] * of[cx, cy, h, u]
        for k in range(step_thr.shape[0]):
            if o > step_thr[k]:
                b += step_coef[k]
        base[u] = b
        if b > m:
            m = b
    for u in range(base.shape[0]):
        E[u] = np.exp(base[u] - m)


@numba.njit(cache=True, inline="always")
def policy_row(E, base, G, H, up, s):
    """s[u] proportional to mu(u | state, u') of Eq. (2), and their sum.

    ``E[u] = exp(base[u] - max base)`` holds every feature but History, ``G[u', u]`` History's
    factor; where the product underflows the scores ``base + H[u', u]`` are exponentiated
    relative to their own maximum instead (an exact log-sum-exp).
    """
    n_a = E.shape[0]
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
    return z


@numba.njit(cache=True, inline="always")
def heading_base(osd, of, cx, cy, h, kinds, thr, coef, energy, base, E):
    """For cell (cx, cy) and heading bin h: the score base[u] of every feature but History, and
    E[u] = exp(base[u] - max_u base)."""
    n_a, p = base.shape[0], kinds.shape[0]
    m = -np.inf
    for u in range(n_a):
        b = 0.0
        for f in range(p):
            if kinds[f] != 3:
                b += coef[f] * raw_feature(kinds[f], thr[f], osd[cx, cy, h, u], of[cx, cy, h, u], u, 0, energy)
        base[u] = b
        if b > m:
            m = b
    for u in range(n_a):
        E[u] = np.exp(base[u] - m)


@numba.njit(cache=True, nogil=True)
def draw(cdf, x):
    """Index i with cdf[i-1] <= x < cdf[i] (binary search; clamped)."""
    lo = 0
    hi = cdf.shape[0] - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if cdf[mid] > x:
            hi = mid
        else:
            lo = mid + 1
    return lo
