"""The transition kernel P(move, next heading | heading, action) of the MDP.

From the discretized unicycle model (paper Eq. 1, ``reference-conventions.md`` section 4):
with control u over one step dt the heading turns to ``w' = w + K u dt`` and the agent moves
to exactly one of its four neighbour cells E, N, W, S, drawn according to the midpoint
heading ``a = w + K u dt / 2``.  For ``a`` in the first quadrant and cell aspect ratio
``r = height / width``::

    a >= atan(r):  P(E) = r tan(pi/2 - a) / 2,   P(N) = 1 - P(E)
    a <  atan(r):  P(N) = tan(a) / (2 r),        P(E) = 1 - P(N)

and the other quadrants are its mirror images.  The kernel of (heading bin, action) averages
this over 200 headings spread evenly over the bin (step 0.025 degrees, lower edge included,
upper excluded) times 100 controls spread evenly over the action's kernel span
(``grid.KERNEL_ACTION_EDGES``, both ends included), each new heading quantized to its bin.

The kernel is an array ``P[k, j, d, k']`` of shape (72, 19, 4, 72): heading bin k, action
j, move d in ``MOVES`` order (E, N, W, S) and next heading bin k'.  Every (k, j) slice sums
to one.  The one-sided sub-sampling of each heading bin makes the kernel very slightly
asymmetric under mirroring (left turn vs right turn); ``tests/test_kernel.py`` bounds it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .grid import DT, GAIN, HEADING_BIN_DEG, KERNEL_ACTION_EDGES, N_ACTIONS, N_HEADINGS

__all__ = ["MOVES", "MOVE_DX", "MOVE_DY", "KernelConfig", "transition_kernel", "step_agents"]

#: The four moves, in the kernel's order.
MOVES: tuple[str, ...] = ("E", "N", "W", "S")
#: Cell offsets of the moves along x and y.
MOVE_DX: np.ndarray = np.array([1, 0, -1, 0], dtype=np.int64)
MOVE_DY: np.ndarray = np.array([0, 1, 0, -1], dtype=np.int64)
MOVE_DX.setflags(write=False)
MOVE_DY.setflags(write=False)


@dataclass(frozen=True)
class KernelConfig:
    """Constants of the transition kernel (section 4).

    Attributes
    ----------
    gain : float
        K, from control units to angular velocity (rad/s); 57.
    dt : float
        Time step dt (s); 5/60.
    aspect : float
        r = cell height / cell width; the published code uses 1.
    n_heading_samples : int
        Headings averaged per heading bin (200, i.e. a 0.025 degree step).
    n_control_samples : int
        Controls averaged per action (100).
    """

    gain: float = GAIN
    dt: float = DT
    aspect: float = 1.0
    n_heading_samples: int = 200
    n_control_samples: int = 100

    def __post_init__(self) -> None:
        if not (self.aspect > 0 and np.isfinite(self.aspect)):
            raise ValueError(f"the kernel's aspect must be a float > 0. Got {self.aspect!r} instead.")
        if self.n_heading_samples < 1 or self.n_control_samples < 1:
            raise ValueError(f"the kernel's sample counts must be >= 1. Got {self.n_heading_samples!r} and "
                             f"{self.n_control_samples!r}.")


def move_probabilities(a: np.ndarray, aspect: float = 1.0) -> np.ndarray:
    """Probabilities of the moves E, N, W, S for midpoint headings ``a`` (radians).

    Parameters
    ----------
    a : ndarray
        Midpoint headings, any real values.
    aspect : float
        Cell height / width r.

    Returns
    -------
    ndarray of shape a.shape + (4,)
        Rows sum to one; at most two entries are nonzero.
    """
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    ref = np.arctan2(np.abs(s), np.abs(c))  # the angle folded into the first quadrant
    steep = ref >= np.arctan(aspect)
    with np.errstate(divide="ignore", invalid="ignore"):
        p_h_steep = aspect * np.tan(np.pi / 2 - ref) / 2
        p_v_flat = np.tan(ref) / (2 * aspect)
    p_h = np.where(steep, p_h_steep, 1.0 - p_v_flat)  # horizontal move (E or W)
    p_v = 1.0 - p_h
    out = np.zeros(a.shape + (4,))
    east = c >= 0
    north = s >= 0
    out[..., 0] = np.where(east, p_h, 0.0)
    out[..., 2] = np.where(east, 0.0, p_h)
    out[..., 1] = np.where(north, p_v, 0.0)
    out[..., 3] = np.where(north, 0.0, p_v)
    return out


def _heading_offsets(config: KernelConfig) -> np.ndarray:
    """Headings within a bin relative to its centre (radians), lower edge included."""
    step = HEADING_BIN_DEG / config.n_heading_samples
    return np.deg2rad(-HEADING_BIN_DEG / 2 + step * np.arange(config.n_heading_samples))


def _controls(config: KernelConfig) -> np.ndarray:
    """Controls spread over each action's kernel span, shape (19, n_control_samples)."""
    lo, hi = KERNEL_ACTION_EDGES[:-1], KERNEL_ACTION_EDGES[1:]
    t = np.linspace(0.0, 1.0, config.n_control_samples)
    return lo[:, None] + (hi - lo)[:, None] * t[None, :]


def transition_kernel(config: KernelConfig = KernelConfig()) -> np.ndarray:
    """The transition kernel ``P[k, j, d, k']`` of shape (72, 19, 4, 72).

    Results are memoized in memory per ``config`` (nothing is written to disk); the returned
    array is read-only.

    Parameters
    ----------
    config : KernelConfig
        Kernel constants; the default follows the published code.

    Returns
    -------
    ndarray of shape (N_HEADINGS, N_ACTIONS, 4, N_HEADINGS)
        ``P[k, j, d, k']``: probability of move ``MOVES[d]`` and next heading bin ``k'`` from
        heading bin ``k`` under action ``j``.
    """
    return _kernel_cached(config)


@lru_cache(maxsize=4)
def _kernel_cached(config: KernelConfig) -> np.ndarray:
    bin_rad = np.deg2rad(HEADING_BIN_DEG)
    quarter = N_HEADINGS // 4  # heading bins per quadrant (18)
    off = _heading_offsets(config)  # (H,)
    turn = config.gain * _controls(config) * config.dt  # (19, C): K u dt
    k = np.arange(quarter)
    # Only the first quadrant of headings is computed: rotating the heading by 90 degrees
    # rotates the moves E -> N -> W -> S and shifts the next heading by 18 bins.
    P0 = np.zeros((quarter, N_ACTIONS, 4, N_HEADINGS))
    for j in range(N_ACTIONS):  # 19 actions, each fully vectorized over its samples
        rel = off[:, None] + turn[j][None, :]  # (H, C) heading change from the bin centre
        # next heading bin: bin of 5k degrees + rel
        k_next = (k[:, None, None] + np.floor(rel / bin_rad + 0.5).astype(np.int64)) % N_HEADINGS
        a = np.mod(k[:, None, None] * bin_rad + off[:, None] + turn[j][None, :] / 2, 2 * np.pi)
        q = np.minimum((a // (np.pi / 2)).astype(np.int64), 3)  # quadrant 0..3
        ref = a - q * (np.pi / 2)
        ref = np.where(q % 2 == 1, np.pi / 2 - ref, ref)  # folded into [0, pi/2]
        p_h = _horizontal_probability(ref, config.aspect)
        d_h = np.where((q == 0) | (q == 3), 0, 2)  # E or W
        d_v = np.where(q <= 1, 1, 3)  # N or S
        base = (k[:, None, None] * 4) * N_HEADINGS
        idx = np.concatenate([(base + d_h * N_HEADINGS + k_next).ravel(),
                              (base + d_v * N_HEADINGS + k_next).ravel()])
        w = np.concatenate([p_h.ravel(), (1.0 - p_h).ravel()])
        P0[:, j] = np.bincount(idx, weights=w, minlength=quarter * 4 * N_HEADINGS).reshape(
            quarter, 4, N_HEADINGS
        )
    P = np.empty((N_HEADINGS, N_ACTIONS, 4, N_HEADINGS))
    for r in range(4):  # the four quadrants of the current heading
        P[r * quarter:(r + 1) * quarter] = np.roll(np.roll(P0, r, axis=2), r * quarter, axis=3)
    P /= P.sum(axis=(2, 3), keepdims=True)
    P.setflags(write=False)
    return P


def _horizontal_probability(ref: np.ndarray, aspect: float) -> np.ndarray:
    """P(horizontal move) for a midpoint heading folded into the first quadrant."""
    with np.errstate(divide="ignore"):
        t = np.tan(ref)
        steep = ref >= np.arctan(aspect)
        return np.where(steep, aspect / np.where(steep, t, 1.0) / 2, 1.0 - t / (2 * aspect))


def step_agents(
    cell_x: np.ndarray,
    cell_y: np.ndarray,
    heading: np.ndarray,
    action: np.ndarray,
    shape: tuple[int, int],
    rng: np.random.Generator,
    kernel: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Move agents one step on a periodic grid, drawing from the kernel.

    Parameters
    ----------
    cell_x, cell_y, heading, action : ndarray of int, shape (n_agents,)
        Current cells, heading bins and chosen actions.
    shape : (n_x, n_y)
        Grid size; the agent wraps around the edges (section 1).
    rng : numpy.random.Generator
        Source of randomness.
    kernel : ndarray, optional
        ``transition_kernel()`` by default.

    Returns
    -------
    (cell_x, cell_y, heading) : tuple of ndarray of int64
        The next state of each agent.
    """
    P = transition_kernel() if kernel is None else kernel
    heading = np.asarray(heading, dtype=np.int64)
    action = np.asarray(action, dtype=np.int64)
    rows = P[heading, action].reshape(heading.shape[0], -1)  # (n, 4 * 72)
    cdf = np.cumsum(rows, axis=1)
    u = rng.random(heading.shape[0]) * cdf[:, -1]
    flat = np.minimum((cdf < u[:, None]).sum(axis=1), rows.shape[1] - 1)
    d, k_next = np.divmod(flat, N_HEADINGS)
    nx, ny = shape
    return (
        (np.asarray(cell_x, dtype=np.int64) + MOVE_DX[d]) % nx,
        (np.asarray(cell_y, dtype=np.int64) + MOVE_DY[d]) % ny,
        k_next.astype(np.int64),
    )
