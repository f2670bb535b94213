"""The one-step reward g(x, y) of paper Eqs. (9)-(10).

For a grid point (x, y) the un-normalized reward sums a polynomial of the distance to every
tree, in multiples of the tree's radius (``reference-conventions.md`` section 7)::

    g_hat(x, y) = sum_i f(d_i(x, y) / r_i),      f(s) = 0 for s >= gamma      (Eq. 9)

The degree-7 polynomial f is fixed by eight conditions (Eq. 10 and the published code)::

    f(0) = f_0,  f(alpha) = 0,  f((alpha + gamma) / 2) = P,  f(0.95 (gamma - alpha) + alpha) = 0.5,
    f(gamma) = 0,  f'(0) = f'((alpha + gamma) / 2) = f'(gamma) = 0,

with gamma = beta / sin(dw / 2), dw = 5 degrees (so gamma = beta / sin(pi / 72)).  The code
states these conditions for f of the distance s in metres to a tree of radius r (f(a r) = 0
and so on); that polynomial is ``f(s / r)`` of the one here, so both are the same reward.
The conditions are solved as one 8 x 8 linear system (no symbolic algebra; the published
code's symbolic solve rounds its constants to nearby rationals, about 1e-6 relative).

``f_0``: the paper writes f(0) = -0.1, the code f(0) = -1 and rescales.  Both are options of
:class:`RewardConfig` (``f_zero="code"``, the default, or ``"paper"``).  The map is then

1. ``g_hat`` over the grid (cell centres), trees farther than ``gamma r`` contributing 0;
2. divided by the largest ``|g_hat|`` over the grid, so the maximum is 1;
3. every cell whose centre lies within r of a tree centre (inside the trunk) is set to
   ``0.1 f(d / r) / |f_0|`` of the nearest such tree (relative distance), a value in
   [-0.1, 0]: the code's ``0.1 f(d)`` for f_0 = -1, and the paper's f itself for f_0 = -0.1.

The range is [-0.1, 1] (paper: "normalize the reward function to be in [-0.1, 1]").

Periodic forests (the artificial forests of section 10): with ``periodic=True`` the grid is
one tile of an infinite periodic forest, and every tree counts at all its lattice images
within reach (the tree lists need not be replicated by the caller).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..core.errors import InputError
from ..mdp.grid import HEADING_BIN_DEG, Grid

__all__ = [
    "PEAK",
    "ALPHA",
    "BETA",
    "F_ZERO",
    "INSIDE_SCALE",
    "SHOULDER",
    "SHOULDER_VALUE",
    "RewardConfig",
    "RewardPolynomial",
    "reward_polynomial",
    "reward_map",
    "reward_map_nbytes",
]

#: P, the peak value of f at s = (alpha + gamma) / 2 (Eq. 10).
PEAK: float = 43.5
#: alpha, the distance (in tree radii) where f crosses zero on its way up (Eq. 10).
ALPHA: float = 1.0
#: beta, the parameter of gamma = beta / sin(dw / 2) (Eq. 10 and below it).
BETA: float = 1.0
#: f(0) per convention: the paper's Eq. (10) and the published code's.
F_ZERO: dict[str, float] = {"paper": -0.1, "code": -1.0}
#: Factor of the inside-a-tree cells, 0.1 f(d) / |f_0| (in [-0.1, 0], section 7).
INSIDE_SCALE: float = 0.1
#: Where the published code's fifth condition sits between alpha and gamma (0.95).
SHOULDER: float = 0.95
#: f at that shoulder point (0.5).
SHOULDER_VALUE: float = 0.5
#: Degree of f (eight conditions).
DEGREE: int = 7


@dataclass(frozen=True)
class RewardConfig:
    """Parameters of the one-step reward (Eqs. 9-10, section 7).

    Attributes
    ----------
    alpha : float
        alpha > 0: f < 0 below alpha tree radii, f > 0 between alpha and gamma.
    beta : float
        beta > 0: gamma = beta / sin(dw / 2), dw = 5 degrees (the angular resolution).
    peak : float
        P, f((alpha + gamma) / 2) = P (43.5).
    f_zero : {"code", "paper"}
        f(0) = -1 (published code, default) or -0.1 (paper Eq. 10).  The normalized map
        differs only through the shape of f; inside-tree cells are in [-0.1, 0] either way.
    periodic : bool
        Treat the grid as one tile of a periodic forest (artificial forests).
    """

    alpha: float = ALPHA
    beta: float = BETA
    peak: float = PEAK
    f_zero: str = "code"
    periodic: bool = False

    def __post_init__(self) -> None:
        for name in ("alpha", "beta", "peak"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                what = f"--{name}" if name != "peak" else "the reward's peak"
                raise InputError(f"{what} must be a float > 0. Got {v!r} instead.")
        if self.f_zero not in F_ZERO:
            raise InputError(f"--f-zero must be one of {sorted(F_ZERO)}. Got {self.f_zero!r} instead.")
        if not self.gamma > self.alpha:
            raise InputError(f"--alpha {self.alpha:g} must be below gamma = --beta / sin(pi/72) = {self.gamma:.4g} "
                             f"(--beta {self.beta:g})")

    @property
    def gamma(self) -> float:
        """gamma = beta / sin(dw / 2) with dw = 5 degrees (in tree radii)."""
        return self.beta / np.sin(np.deg2rad(HEADING_BIN_DEG) / 2.0)

    @property
    def f0(self) -> float:
        return F_ZERO[self.f_zero]

    def to_dict(self) -> dict:
        return {"alpha": self.alpha, "beta": self.beta, "peak": self.peak, "f_zero": self.f_zero,
                "f0": self.f0, "gamma": self.gamma, "periodic": self.periodic,
                "inside_scale": INSIDE_SCALE}


@dataclass(frozen=True)
class RewardPolynomial:
    """The polynomial f of Eq. (10) in the scaled variable x = s / gamma.

    Attributes
    ----------
    config : RewardConfig
    coef : ndarray of shape (8,)
        Coefficients c_0..c_7 of f(s) = sum_n c_n (s / gamma)^n (scaling by gamma keeps the
        linear system well conditioned).
    """

    config: RewardConfig
    coef: np.ndarray

    def __call__(self, s: np.ndarray | float, clip: bool = True) -> np.ndarray:
        """f(s) for distances s in tree radii; 0 for s >= gamma when ``clip``."""
        s = np.asarray(s, dtype=float)
        v = np.polynomial.polynomial.polyval(s / self.config.gamma, self.coef)
        return np.where(s >= self.config.gamma, 0.0, v) if clip else v

    def derivative(self, s: np.ndarray | float) -> np.ndarray:
        """f'(s) (per tree radius) of the polynomial, unclipped."""
        d = np.polynomial.polynomial.polyder(self.coef) / self.config.gamma
        return np.polynomial.polynomial.polyval(np.asarray(s, dtype=float) / self.config.gamma, d)

    @cached_property
    def conditions(self) -> list[tuple[str, float, int, float]]:
        """The eight conditions as (label, s, order of derivative, target value)."""
        return _conditions(self.config)


def _conditions(cfg: RewardConfig) -> list[tuple[str, float, int, float]]:
    a, g = cfg.alpha, cfg.gamma
    mid = (a + g) / 2.0
    shoulder = SHOULDER * (g - a) + a
    return [
        ("f(0) = f_0", 0.0, 0, cfg.f0),
        ("f(alpha) = 0", a, 0, 0.0),
        ("f((alpha+gamma)/2) = P", mid, 0, cfg.peak),
        ("f(0.95 (gamma-alpha) + alpha) = 0.5", shoulder, 0, SHOULDER_VALUE),
        ("f(gamma) = 0", g, 0, 0.0),
        ("f'(0) = 0", 0.0, 1, 0.0),
        ("f'((alpha+gamma)/2) = 0", mid, 1, 0.0),
        ("f'(gamma) = 0", g, 1, 0.0),
    ]


def reward_polynomial(config: RewardConfig = RewardConfig()) -> RewardPolynomial:
    """Solve the eight conditions of Eq. (10) for the degree-7 polynomial f.

    Parameters
    ----------
    config : RewardConfig

    Returns
    -------
    RewardPolynomial
        ``f(s)`` for s in tree radii.

    Notes
    -----
    In x = s / gamma a condition f^(m)(s) = v reads ``sum_n c_n d^m/dx^m x^n = v gamma^m``; the
    eight rows form a confluent Vandermonde system solved by LU (``numpy.linalg.solve``).
    """
    g = config.gamma
    n = np.arange(DEGREE + 1)
    rows, rhs = [], []
    for _, s, order, value in _conditions(config):
        x = s / g
        if order == 0:
            rows.append(x ** n)
            rhs.append(value)
        else:
            rows.append(np.where(n >= 1, n * x ** np.maximum(n - 1, 0), 0.0))
            rhs.append(value * g)
    coef = np.linalg.solve(np.array(rows), np.array(rhs))
    coef.setflags(write=False)
    return RewardPolynomial(config, coef)


def _tree_arrays(forest) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    try:
        tx = np.asarray(forest["x"], dtype=float).ravel()
        ty = np.asarray(forest["y"], dtype=float).ravel()
        tr = np.asarray(forest["r"], dtype=float).ravel()
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise InputError(f"the trees must have columns x, y, r ({exc})") from exc
    if not (tx.size == ty.size == tr.size):
        raise InputError("the trees' columns x, y, r differ in length")
    if not (np.isfinite(tx).all() and np.isfinite(ty).all() and np.isfinite(tr).all()):
        raise InputError("the trees' x, y, r hold NaN or inf")
    if (tr <= 0).any():
        raise InputError(f"the trees' radii r must be > 0. Got {tr.min()}")
    return tx, ty, tr


def _window(lo: float, w: float, c: float, reach: float, n: int, periodic: bool) -> np.ndarray:
    """Cell indices (unwrapped when periodic) whose centres may be within ``reach`` of c."""
    i0 = int(np.floor((c - reach - lo) / w)) - 1
    i1 = int(np.ceil((c + reach - lo) / w)) + 1
    if not periodic:
        i0, i1 = max(i0, 0), min(i1, n - 1)
    return np.arange(i0, i1 + 1)


def reward_map_nbytes(grid: Grid) -> int:
    """Bytes :func:`reward_map` holds at its peak: four float64 maps of the grid (the sum, the
    nearest tree inside, its absolute value, the result) and a boolean mask."""
    return int(grid.n_x) * int(grid.n_y) * (4 * 8 + 1)


def reward_map(forest, grid: Grid, config: RewardConfig = RewardConfig(),
               return_raw: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """The normalized one-step reward of every cell (Eqs. 9-10, section 7).

    Parameters
    ----------
    forest : DataFrame or mapping
        Trees with columns ``x``, ``y`` (centres, m) and ``r`` (radius, m).
    grid : Grid
        Cells whose centres the reward is evaluated at.
    config : RewardConfig
        ``config.periodic`` counts every lattice image of each tree (period = the grid's
        extent), for artificial forests.
    return_raw : bool
        Also return the un-normalized sum ``g_hat`` (Eq. 9).

    Returns
    -------
    ndarray of shape (n_x, n_y)
        The reward R[cell_x, cell_y] in [-0.1, 1]; (R, g_hat) if ``return_raw``.

    Notes
    -----
    One pass per tree over the cells of its bounding box (the reach gamma r is a few metres,
    about 200 cells for the experimental forest); cost is O(trees x cells per tree).
    """
    tx, ty, tr = _tree_arrays(forest)
    f = reward_polynomial(config)
    g = config.gamma
    nx, ny = grid.n_x, grid.n_y
    wx, wy = grid.width_x, grid.width_y
    raw = np.zeros((nx, ny))
    inside_rel = np.full((nx, ny), np.inf)  # smallest d / r over trees containing the cell
    for x0, y0, r in zip(tx, ty, tr):  # a loop over trees, vectorized over their cells
        reach = g * r
        ix = _window(grid.x_min, wx, x0, reach, nx, config.periodic)
        iy = _window(grid.y_min, wy, y0, reach, ny, config.periodic)
        if ix.size == 0 or iy.size == 0:
            continue
        dx = grid.x_min + (ix + 0.5) * wx - x0
        dy = grid.y_min + (iy + 0.5) * wy - y0
        s = np.hypot(dx[:, None], dy[None, :]) / r
        near = s < g
        if not near.any():
            continue
        qx, qy = np.nonzero(near)
        cx = ix[qx] % nx
        cy = iy[qy] % ny
        sv = s[qx, qy]
        np.add.at(raw, (cx, cy), f(sv))
        ins = sv < 1.0
        if ins.any():
            np.minimum.at(inside_rel, (cx[ins], cy[ins]), sv[ins])
    top = np.abs(raw).max()
    R = raw / top if top > 0 else raw.copy()
    inside = np.isfinite(inside_rel)
    R[inside] = INSIDE_SCALE * f(inside_rel[inside]) / abs(config.f0)
    return (R, raw) if return_raw else R
