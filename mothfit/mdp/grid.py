"""The discretized state and action spaces of the MDP.

The state of the MDP is x = (cell_x, cell_y, heading bin) (paper, "The unicycle model"), the
action u is the discretized angular velocity. This module fixes the conventions of the
published analysis (``reference-conventions.md`` sections 1-2) with 0-based indices:

* cell ``q`` along an axis covers ``[lo + q * width, lo + (q + 1) * width)``, centre
  ``lo + (q + 1/2) * width``; positions outside the extent are clipped to the edge cells;
* heading bin ``k`` (0..71) covers ``[5k - 2.5, 5k + 2.5)`` degrees, centre ``5k`` degrees;
* action ``j`` (0..18) is the j-th of 19 log-spaced control intervals; action 0 is the
  hardest turn with negative control, action 9 the middle one (|u| < 0.001), action 18 the
  hardest turn with positive control (positive control increases the heading angle).

The nominal cell side is the published 0.23 m (:data:`CELL_SIDE`) and the extent the
bounding box of the data; :class:`GridSpec` sets either for another experiment, and
:func:`add_grid_options` / :func:`grid_options` are the tools' ``--cell-size`` and
``--extent`` options.

Everything here is plain numpy; no function loops over samples.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from ..core.errors import InputError
from ..core.numbers import log_spaced

__all__ = [
    "DT",
    "SPEED",
    "CELL_SIDE",
    "N_HEADINGS",
    "HEADING_BIN_DEG",
    "N_ACTIONS",
    "U_MAX",
    "U_MIN_ABS",
    "GAIN",
    "FOG_SIM",
    "ACTION_EDGES",
    "ACTION_CENTRES",
    "KERNEL_ACTION_EDGES",
    "MAX_CELLS",
    "Grid",
    "GridSpec",
    "add_grid_options",
    "grid_options",
    "heading_bin",
    "heading_centre",
    "wrap_angle",
    "action_of_control",
]

#: Time step dt of the discretized unicycle model (s): one MDP step every 5 frames at 60 Hz.
DT: float = 5.0 / 60.0
#: Forward speed v of the virtual forest relative to the moth (m/s).
SPEED: float = 2.0
#: Nominal cell side floor(v * dt * sqrt(2) * 100) / 100 = 0.23 m (section 1).
CELL_SIDE: float = float(np.floor(SPEED * DT * np.sqrt(2.0) * 100.0) / 100.0)
#: Most cells a grid built from options may have (a guard against a mistyped --cell-size).
MAX_CELLS: int = 10**8
#: Number of heading bins (5 degrees each).
N_HEADINGS: int = 72
#: Width of one heading bin in degrees.
HEADING_BIN_DEG: float = 360.0 / N_HEADINGS
#: Number of actions |U| = 2m + 1 = 19.
N_ACTIONS: int = 19
#: Largest control magnitude; controls past +-U_MAX fall into the end actions.
U_MAX: float = 0.6
#: Half width of the middle action [-0.001, 0.001].
U_MIN_ABS: float = 0.001
#: Gain K from control units to angular velocity (rad/s): omega' = omega + K u dt (section 4).
GAIN: float = 57.0
#: Fog distance F (m) of every simulation and evaluation (the paper's 6.6; data samples use
#: their trial's fog_max instead).
FOG_SIM: float = 6.6


def _log_edges(lo: float, hi: float, n_half: int) -> np.ndarray:
    g = log_spaced(lo, hi, n_half)
    return np.sort(np.concatenate([-g, g]))


#: The 20 action boundaries u0 = sort([-g, g]), g = logspace(log10 0.001, log10 0.6, 10)
#: (:func:`mothfit.core.numbers.log_spaced`: the same bits on every CPU).
ACTION_EDGES: np.ndarray = _log_edges(U_MIN_ABS, U_MAX, (N_ACTIONS + 1) // 2)
ACTION_EDGES.setflags(write=False)
#: Action centres uf(j) = (u0(j) + u0(j + 1)) / 2; the middle one is 0.
ACTION_CENTRES: np.ndarray = 0.5 * (ACTION_EDGES[:-1] + ACTION_EDGES[1:])
ACTION_CENTRES.setflags(write=False)


def _kernel_edges() -> np.ndarray:
    mid = 0.5 * (ACTION_CENTRES[:-1] + ACTION_CENTRES[1:])
    return np.concatenate([[-U_MAX], mid, [U_MAX]])


#: The transition kernel's binning (section 2): action j spans
#: [(uf(j-1) + uf(j)) / 2, (uf(j) + uf(j+1)) / 2], with the outer ends at +-0.6.
KERNEL_ACTION_EDGES: np.ndarray = _kernel_edges()
KERNEL_ACTION_EDGES.setflags(write=False)


def action_of_control(control: np.ndarray | float) -> np.ndarray:
    """Map control values to action indices (section 2).

    Action ``j`` holds ``ACTION_EDGES[j] <= c < ACTION_EDGES[j + 1]``; controls below -0.6
    go to action 0 and controls at or above 0.6 to action 18.

    Parameters
    ----------
    control : array_like of float
        Control values (the summed control of a merged sample, section 3).

    Returns
    -------
    ndarray of int64
        Action indices in ``0 .. N_ACTIONS - 1``, same shape as ``control``.
    """
    c = np.asarray(control, dtype=float)
    if np.isnan(c).any():
        raise ValueError("the control holds NaN; expected finite values")
    j = np.searchsorted(ACTION_EDGES, c, side="right") - 1
    return np.clip(j, 0, N_ACTIONS - 1).astype(np.int64)


def wrap_angle(rad: np.ndarray | float) -> np.ndarray:
    """Wrap angles (radians) into ``[-2.5, 357.5)`` degrees, the range the heading bins tile."""
    half = np.deg2rad(HEADING_BIN_DEG / 2.0)
    return np.mod(np.asarray(rad, dtype=float) + half, 2.0 * np.pi) - half


def heading_bin(rad: np.ndarray | float) -> np.ndarray:
    """Heading bin (0..71) of angles in radians; bin k covers [5k - 2.5, 5k + 2.5) degrees."""
    deg = np.rad2deg(np.asarray(rad, dtype=float))
    k = np.floor(np.mod(deg + HEADING_BIN_DEG / 2.0, 360.0) / HEADING_BIN_DEG)
    return (k.astype(np.int64)) % N_HEADINGS


def heading_centre(k: np.ndarray | int) -> np.ndarray:
    """Centre of heading bin ``k`` in radians (5k degrees)."""
    return np.deg2rad(HEADING_BIN_DEG * np.asarray(k, dtype=float))


@dataclass(frozen=True)
class Grid:
    """A rectangular grid of cells over the forest plane.

    Attributes
    ----------
    x_min, x_max, y_min, y_max : float
        Extent (m): min and max over all trajectory positions and tree centres.
    n_x, n_y : int
        Number of cells, ``ceil((max - min) / cell_size)`` per axis.
    cell_size : float
        The nominal cell side (m) the grid was built with (``from_extent``'s ``cell_side``,
        the tools' ``--cell-size``; default the published 0.23 m). The actual cell widths
        are :attr:`width_x` and :attr:`width_y` (at most ``cell_size`` from ``from_extent``).
    """

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    n_x: int
    n_y: int
    cell_size: float = CELL_SIDE

    def __post_init__(self) -> None:
        for name in ("x_min", "x_max", "y_min", "y_max"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"the grid's {name} must be finite. Got {getattr(self, name)!r}.")
        if not (self.x_max > self.x_min and self.y_max > self.y_min):
            raise ValueError(
                f"the grid's extent must have x_max > x_min and y_max > y_min. Got "
                f"x [{self.x_min}, {self.x_max}], y [{self.y_min}, {self.y_max}]."
            )
        if self.n_x < 1 or self.n_y < 1:
            raise ValueError(f"the grid's n_x and n_y must be >= 1. Got {self.n_x} x {self.n_y}.")
        if not (np.isfinite(self.cell_size) and self.cell_size > 0):
            raise ValueError(f"the grid's cell size must be a finite number > 0. Got {self.cell_size!r}.")

    @classmethod
    def from_extent(
        cls, x_min: float, x_max: float, y_min: float, y_max: float, cell_side: float = CELL_SIDE
    ) -> "Grid":
        """Grid covering an extent with cells of side at most ``cell_side`` (section 1)."""
        n_x = int(np.ceil((x_max - x_min) / cell_side))
        n_y = int(np.ceil((y_max - y_min) / cell_side))
        return cls(float(x_min), float(x_max), float(y_min), float(y_max), max(n_x, 1), max(n_y, 1),
                   float(cell_side))

    @classmethod
    def from_points(cls, xs: Iterable[np.ndarray], ys: Iterable[np.ndarray],
                    cell_side: float = CELL_SIDE) -> "Grid":
        """Grid over the bounding box of several point sets (trajectories and tree centres).

        NaN coordinates are ignored, so rows dropped later for a NaN heading still count.
        """
        x = np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in xs])
        y = np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in ys])
        if not np.isfinite(x).any() or not np.isfinite(y).any():
            raise ValueError("no finite coordinates to span a grid over")
        return cls.from_extent(np.nanmin(x), np.nanmax(x), np.nanmin(y), np.nanmax(y), cell_side)

    @property
    def width_x(self) -> float:
        """Actual cell width along x, ``(x_max - x_min) / n_x`` (a little under 0.23 m)."""
        return (self.x_max - self.x_min) / self.n_x

    @property
    def width_y(self) -> float:
        """Actual cell height along y."""
        return (self.y_max - self.y_min) / self.n_y

    @property
    def shape(self) -> tuple[int, int]:
        """``(n_x, n_y)``."""
        return (self.n_x, self.n_y)

    @property
    def n_cells(self) -> int:
        return self.n_x * self.n_y

    def cell_x(self, x: np.ndarray | float) -> np.ndarray:
        """0-based cell index along x: ``floor((x - x_min) / width_x)`` clipped to the grid."""
        q = np.floor((np.asarray(x, dtype=float) - self.x_min) / self.width_x)
        return np.clip(q, 0, self.n_x - 1).astype(np.int64)

    def cell_y(self, y: np.ndarray | float) -> np.ndarray:
        """0-based cell index along y."""
        q = np.floor((np.asarray(y, dtype=float) - self.y_min) / self.width_y)
        return np.clip(q, 0, self.n_y - 1).astype(np.int64)

    def centre_x(self, q: np.ndarray | int) -> np.ndarray:
        """x coordinate of the centre of cell column ``q``."""
        return self.x_min + (np.asarray(q, dtype=float) + 0.5) * self.width_x

    def centre_y(self, q: np.ndarray | int) -> np.ndarray:
        """y coordinate of the centre of cell row ``q``."""
        return self.y_min + (np.asarray(q, dtype=float) + 0.5) * self.width_y

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("x_min", "x_max", "y_min", "y_max", "n_x", "n_y")}


def _cell_size_error(value) -> InputError:
    return InputError(f"--cell-size must be a finite number of metres > 0 (default {CELL_SIDE:g}). "
                      f"Got {value!r} instead.")


def _extent_error(value, why: str = "") -> InputError:
    return InputError(f"--extent must be XMIN:XMAX:YMIN:YMAX, four finite numbers of metres with "
                      f"XMAX > XMIN and YMAX > YMIN{why}. Got {value!r} instead.")


@dataclass(frozen=True)
class GridSpec:
    """How the grid of a data set is built: the cell size and the extent.

    Attributes
    ----------
    cell_size : float
        Nominal cell side (m), default the published 0.23 m (:data:`CELL_SIDE`). Each axis
        gets ``ceil(length / cell_size)`` cells, so the actual width is a little under it.
    extent : tuple of 4 floats or None
        ``(x_min, x_max, y_min, y_max)`` in metres; None (the default): the bounding box of
        every trajectory position and tree centre (section 1).

    Raises
    ------
    InputError
        A cell size that is not a finite number > 0, or an extent that is not four finite
        numbers with ``x_max > x_min`` and ``y_max > y_min``.
    """

    cell_size: float = CELL_SIDE
    extent: tuple | None = None

    def __post_init__(self) -> None:
        c = self.cell_size
        if isinstance(c, bool) or not isinstance(c, (int, float, np.floating, np.integer)) \
                or not (math.isfinite(c) and c > 0):
            raise _cell_size_error(c)
        object.__setattr__(self, "cell_size", float(c))
        if self.extent is not None:
            e = tuple(self.extent)
            if len(e) != 4 or not all(isinstance(v, (int, float, np.floating, np.integer))
                                      and not isinstance(v, bool) and math.isfinite(v) for v in e) \
                    or not (e[1] > e[0] and e[3] > e[2]):
                raise _extent_error(self.extent)
            object.__setattr__(self, "extent", tuple(float(v) for v in e))

    @property
    def is_default(self) -> bool:
        """The published grid: 0.23 m cells over the data's bounding box."""
        return self.extent is None and self.cell_size == CELL_SIDE

    def build(self, xs: Iterable[np.ndarray], ys: Iterable[np.ndarray], inside=None) -> Grid:
        """The grid over point sets (trajectories, trees): :meth:`Grid.from_points` with this
        cell size, or :meth:`Grid.from_extent` over the extent set.

        Parameters
        ----------
        xs, ys : iterables of arrays
            Coordinates (m) the grid spans when no extent is set; NaN ignored.
        inside : (x, y) arrays, optional
            Points a set extent must contain (the trajectory positions; trees may lie outside).

        Raises
        ------
        InputError
            The grid would have more than :data:`MAX_CELLS` cells, or a point of ``inside``
            lies outside the extent set.
        """
        if self.extent is not None and inside is not None:
            px, py = (np.ravel(np.asarray(a, dtype=float)) for a in inside)
            ok = np.isfinite(px) & np.isfinite(py)
            px, py = px[ok], py[ok]
            x0, x1, y0, y1 = self.extent
            if px.size and (px.min() < x0 or px.max() > x1 or py.min() < y0 or py.max() > y1):
                raise InputError(
                    f"--extent {x0:g}:{x1:g}:{y0:g}:{y1:g}: must contain every trajectory position; "
                    f"they span x [{px.min():.6g}, {px.max():.6g}], y [{py.min():.6g}, {py.max():.6g}]")
        if self.extent is None:
            xs = [np.ravel(np.asarray(a, dtype=float)) for a in xs]
            ys = [np.ravel(np.asarray(a, dtype=float)) for a in ys]
            x = np.concatenate(xs) if xs else np.zeros(0)
            y = np.concatenate(ys) if ys else np.zeros(0)
            fx, fy = x[np.isfinite(x)], y[np.isfinite(y)]
            lengths = (np.ptp(fx) if fx.size else 0.0, np.ptp(fy) if fy.size else 0.0)
        else:
            x0, x1, y0, y1 = self.extent
            lengths = (x1 - x0, y1 - y0)
        n = float(np.ceil(lengths[0] / self.cell_size)) * float(np.ceil(lengths[1] / self.cell_size))
        if not n <= MAX_CELLS:  # also a cell size so small that the count overflows
            raise InputError(f"--cell-size {self.cell_size:g}: gives a grid of {n:.3g} cells over "
                             f"{lengths[0]:.4g} x {lengths[1]:.4g} m; expected at most {MAX_CELLS:.0e} "
                             "(a larger cell size, or a smaller --extent)")
        if self.extent is None:
            return Grid.from_points(xs, ys, self.cell_size)
        return Grid.from_extent(*self.extent, cell_side=self.cell_size)

    def to_dict(self) -> dict:
        return {"cell_size": self.cell_size, "extent": None if self.extent is None else list(self.extent)}


_NUM = r"(?:(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|inf|infinity|nan)"
#: What argparse takes for a value, not an option, when it starts with a minus sign: a number
#: (``-1e-3``, ``-inf``) or a colon-separated list of them (``--extent -80:62:-82:57``).
_NEGATIVE_VALUE = re.compile(rf"^-{_NUM}(?::-?{_NUM})*$", re.IGNORECASE)


def add_grid_options(parser) -> None:
    """Add ``--cell-size METRES`` and ``--extent XMIN:XMAX:YMIN:YMAX`` to an argparse parser
    (see :func:`grid_options`).

    The parser also takes ``-inf``, ``-1e-3`` or ``-80:62:-82:57`` as a value rather than an
    unknown option, so that a bad or negative value is this module's one-line error.
    """
    parser.add_argument("--cell-size", default=None, metavar="METRES",
                        help=f"side of the grid cells (default {CELL_SIDE:g}, the published grid)")
    parser.add_argument("--extent", default=None, metavar="XMIN:XMAX:YMIN:YMAX",
                        help="the area the grid covers, in metres (default: every trajectory position "
                             "and tree)")
    if hasattr(parser, "_negative_number_matcher"):  # argparse's own, for -1 and -.5 only
        parser._negative_number_matcher = _NEGATIVE_VALUE


def grid_options(args) -> GridSpec:
    """The :class:`GridSpec` of parsed ``--cell-size`` / ``--extent`` options (defaults if absent).

    Raises
    ------
    InputError
        One line naming the option and what it expects.
    """
    size, extent = getattr(args, "cell_size", None), getattr(args, "extent", None)
    cell = CELL_SIDE
    if size is not None:
        try:
            cell = float(str(size).strip())
        except ValueError:
            raise _cell_size_error(size) from None
        if not (math.isfinite(cell) and cell > 0):
            raise _cell_size_error(size)
    box = None
    if extent is not None:
        parts = str(extent).split(":")
        try:
            box = tuple(float(p) for p in parts)
        except ValueError:
            raise _extent_error(extent) from None
        if len(box) != 4 or not all(math.isfinite(v) for v in box) or not (box[1] > box[0] and box[3] > box[2]):
            raise _extent_error(extent)
    return GridSpec(cell, box)
