"""A Gymnasium environment of the paper's MDP in any forest: :class:`ForestEnv`.

The MDP of the paper, the one :mod:`mothfit.evaluate.simulation` flies by Monte Carlo, as a
``gymnasium.Env`` that any reinforcement-learning code can drive:

* the state is (cell x, cell y, heading bin w, previous action u'); the action one of the
  19 turn actions (``Discrete(19)``);
* a step draws (move d, next heading w') from the transition kernel P(d, w' | w, u)
  (:mod:`mothfit.mdp.kernel`), moves to the neighbour cell in direction d on the periodic grid and
  pays the reward of the cell moved into (the reward map of :mod:`mothfit.world.reward`, Eq. 3);
* ``observation="state"`` returns the state (``MultiDiscrete([n_x, n_y, 72, 19])``),
  ``observation="features"`` the 19 x p feature matrix phi(x, u) of the current state (rows
  = actions; read from the state-space table at fog 6.6 and standardized when a
  standardization is given), so that a Boltzmann policy's scores are ``obs @ theta``;
* ``reset`` draws the start as :func:`mothfit.evaluate.simulation.simulate` does: the cell from the
  data's empirical occupancy in the experimental forest (uniform elsewhere), the heading
  uniformly over the 72 bins, the previous action from the data's action frequencies; with
  ``seed`` it is reproducible. The task is continuing: ``terminated`` is never set; the
  registered ``mothfit/Forest-v0`` ends episodes by ``truncated`` after
  :data:`MAX_EPISODE_STEPS` steps.

The forest is any the toolkit builds (:class:`mothfit.world.builder.World`): the experimental one of
a data folder (``data``, default the embedded synthetic set), an artificial one (``forest=
"paper:N"`` or ``"code:K"``) or a user's obstacle map (``obstacles``: a frame or table of x,
y, r). The transition model is exposed: :attr:`ForestEnv.kernel` and :attr:`ForestEnv.reward`.

gymnasium is the optional extra ``rl``: ``pip install 'mothfit[rl]'``.
"""

from __future__ import annotations

import re

import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError:  # the optional extra
    raise ImportError("mothfit.env needs gymnasium, the optional extra 'rl' (pip install 'mothfit[rl]')") from None

from .core.errors import InputError
from .data.dataset import DEFAULT_DATA_DIR
from .mdp.grid import N_ACTIONS, N_HEADINGS
from .mdp.kernel import MOVE_DX, MOVE_DY, MOVES, transition_kernel
from .world.builder import World, make_world
from .world.reward import RewardConfig

__all__ = ["ENV_ID", "MAX_EPISODE_STEPS", "ForestEnv"]

_THRESHOLD = re.compile(r"^OSD\(([0-9.eE+-]+)\)$")

#: The registered id.
ENV_ID: str = "mothfit/Forest-v0"
#: Episode length of the registered environment (``truncated`` afterwards).
MAX_EPISODE_STEPS: int = 10_000


def _standardization(standardization, names):
    if standardization is None:
        return None
    from .features import Standardization

    std = standardization if isinstance(standardization, Standardization) else Standardization.from_dict(standardization)
    return std.select(names)


class ForestEnv(gym.Env):
    """The paper's MDP in one forest (see the module docstring).

    Parameters
    ----------
    data : path, optional
        Data folder: its experimental forest (default), or the weights and start of the
        others. Default the embedded synthetic set.
    forest : str, optional
        An artificial forest, ``"paper:N"`` or ``"code:K"`` (:mod:`mothfit.forests`).
    obstacles : DataFrame or path, optional
        A user's obstacle map: a frame or a csv/parquet table of x, y, r
        (:func:`mothfit.world.make_world`).
    world : mothfit.world.builder.World, optional
        A world built beforehand (takes precedence).
    observation : {"state", "features"}
    features : sequence of str, optional
        Feature names of ``observation="features"`` (default the Table 1 set).
    standardization : Standardization or dict, optional
        Applied to the features (a theta.json's ``standardization``); None: raw features.
    theta : path or ThetaFile, optional
        Take ``features`` and ``standardization`` from this theta.json (they override the two
        arguments above).
    reward_config : RewardConfig
    render_mode : {None, "ansi"}
    max_memory : int or str, optional
        Limit on the state-space table that ``observation="features"`` builds (all 72
        headings at fog 6.6: 0.11 GB and a few seconds for the synthetic forest, 3.7 GB and
        about a minute for the experimental one).
    """

    metadata = {"render_modes": ["ansi"]}

    def __init__(self, data=None, *, forest: str | None = None, obstacles=None, world: World | None = None,
                 observation: str = "state", features=None, standardization=None, theta=None,
                 reward_config: RewardConfig = RewardConfig(), render_mode: str | None = None,
                 max_memory=None):
        if observation not in ("state", "features"):
            raise InputError(f"observation must be 'state' or 'features'. Got {observation!r} instead.")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise InputError(f"render_mode must be None or 'ansi'. Got {render_mode!r} instead.")
        if sum(x is not None for x in (forest, obstacles, world)) > 1:
            raise InputError("give one of forest=, obstacles= and world=, not several")
        if world is None:
            where = forest if forest is not None else obstacles if obstacles is not None else "experimental"
            world = make_world(where, DEFAULT_DATA_DIR if data is None else data, reward_config)
        self.world = world
        self.render_mode = render_mode
        self.observation = observation
        g = world.grid
        #: The transition kernel P[w, u, d, w'] (72, 19, 4, 72) and the reward map (n_x, n_y).
        self.kernel = transition_kernel()
        self.reward = np.asarray(world.reward, dtype=float)
        self._cdf = np.cumsum(self.kernel.reshape(N_HEADINGS, N_ACTIONS, -1), axis=2)
        occ = np.ones(g.n_cells) if world.occupancy is None else np.asarray(world.occupancy, dtype=float)
        self._start_cdf = np.cumsum(occ) / occ.sum()
        w = np.asarray(world.weights, dtype=float)
        self._prev_cdf = np.cumsum(w) / w.sum()
        self.action_space = spaces.Discrete(N_ACTIONS)
        if theta is not None:
            from .fit.theta import ThetaFile, load_theta

            tf = theta if isinstance(theta, ThetaFile) else load_theta(theta)
            features, standardization = tuple(tf.features), tf.standardization
        self.table = None
        if observation == "features":
            from .features import DEFAULT_FEATURES, check_names

            self.features = check_names(DEFAULT_FEATURES if features is None else features)
            std = _standardization(standardization, self.features)
            p = len(self.features)
            self._shift = np.zeros(p) if std is None else np.asarray(std.shift)
            self._scale = np.ones(p) if std is None else np.asarray(std.scale)
            self.table = world.table(max_memory=max_memory)  # all 72 headings, fog 6.6
            low, high = self._compile_features()
            self.observation_space = spaces.Box(low, high, shape=(N_ACTIONS, p), dtype=np.float64)
        else:
            self.features = ()
            self.observation_space = spaces.MultiDiscrete([g.n_x, g.n_y, N_HEADINGS, N_ACTIONS])
        self.state = np.zeros(4, dtype=np.int64)

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a new episode; ``options={"state": (cx, cy, w, u')}`` sets the start state."""
        super().reset(seed=seed)
        g = self.world.grid
        if options and options.get("state") is not None:
            s = np.asarray(options["state"], dtype=np.int64).ravel()
            if s.size != 4 or not (0 <= s[0] < g.n_x and 0 <= s[1] < g.n_y and 0 <= s[2] < N_HEADINGS
                                   and 0 <= s[3] < N_ACTIONS):
                raise InputError(f"options['state'] must be (cell_x, cell_y, heading_bin, prev_action) "
                                 f"inside {g.n_x} x {g.n_y} x 72 x 19. Got {options['state']!r}.")
            self.state = s.copy()
        else:
            rng = self.np_random
            c = min(int(np.searchsorted(self._start_cdf, rng.random(), side="right")), g.n_cells - 1)
            w = min(int(rng.random() * N_HEADINGS), N_HEADINGS - 1)
            up = min(int(np.searchsorted(self._prev_cdf, rng.random(), side="right")), N_ACTIONS - 1)
            self.state = np.array([c // g.n_y, c % g.n_y, w, up], dtype=np.int64)
        return self._observe(), {}

    def step(self, action):
        """One step of the MDP: (observation, reward, terminated=False, truncated=False, info)."""
        if not self.action_space.contains(action):
            raise InputError(f"action must be an int in 0..{N_ACTIONS - 1}. Got {action!r} instead.")
        u = int(action)
        cx, cy, w, _ = (int(v) for v in self.state)
        row = self._cdf[w, u]
        idx = min(int(np.searchsorted(row, self.np_random.random() * row[-1], side="right")), row.size - 1)
        d, w_next = divmod(idx, N_HEADINGS)
        g = self.world.grid
        cx, cy = (cx + int(MOVE_DX[d])) % g.n_x, (cy + int(MOVE_DY[d])) % g.n_y
        self.state = np.array([cx, cy, w_next, u], dtype=np.int64)
        return self._observe(), float(self.reward[cx, cy]), False, False, {"move": MOVES[d]}

    def render(self):
        if self.render_mode == "ansi":
            cx, cy, w, up = (int(v) for v in self.state)
            return (f"cell ({cx}, {cy}) of {self.world.grid.n_x} x {self.world.grid.n_y}, heading "
                    f"{5 * w} deg, previous action {up}, reward here {self.reward[cx, cy]:+.4f}")
        return None

    # ------------------------------------------------------------------ observations
    def _compile_features(self) -> tuple[np.ndarray, np.ndarray]:
        """Split the features into table reads (OSD, OSD(t), OF) and action-only columns (one
        block per previous action), check them against ``table.features`` on random states
        and return the observation bounds."""
        t, names, p = self.table, self.features, len(self.features)
        self._cols = []  # per feature: ("osd", None), ("osd>", threshold), ("of", None) or ("action", None)
        for nm in names:
            m = _THRESHOLD.match(nm)
            self._cols.append(("osd", None) if nm == "OSD" else ("of", None) if nm == "OF"
                              else ("osd>", float(m.group(1))) if m else ("action", None))
        ups = np.arange(N_ACTIONS)
        zero = np.zeros(N_ACTIONS, dtype=np.int64)
        self._action = t.features(names, zero, zero, zero, ups)  # (19 previous actions, 19, p)
        rng = np.random.default_rng(0)
        g, n = self.world.grid, 64
        states = np.stack([rng.integers(0, g.n_x, n), rng.integers(0, g.n_y, n),
                           rng.integers(0, N_HEADINGS, n), rng.integers(0, N_ACTIONS, n)], axis=1)
        ref = t.features(names, *states.T)
        if not all(np.array_equal(self._raw(s), ref[i]) for i, s in enumerate(states)):
            raise InputError(f"features {list(names)}: the environment's table reads differ from "
                             "mothfit.features")
        lo, hi = self._action.min(axis=(0, 1)), self._action.max(axis=(0, 1))
        for f, (kind, _) in enumerate(self._cols):
            arr = t.osd if kind == "osd" else t.of if kind == "of" else None
            if kind == "osd>":
                lo[f], hi[f] = 0.0, 1.0
            elif arr is not None:
                lo[f], hi[f] = float(arr.min()), float(arr.max())
        lo, hi = (lo - self._shift) / self._scale, (hi - self._shift) / self._scale
        pad = 1e-9 * (1.0 + np.maximum(np.abs(lo), np.abs(hi)))
        return np.broadcast_to(lo - pad, (N_ACTIONS, p)).copy(), np.broadcast_to(hi + pad, (N_ACTIONS, p)).copy()

    def _raw(self, state) -> np.ndarray:
        cx, cy, w, up = (int(v) for v in state)
        raw = self._action[up].copy()
        for f, (kind, thr) in enumerate(self._cols):
            if kind == "osd":
                raw[:, f] = self.table.osd[cx, cy, w]
            elif kind == "osd>":
                raw[:, f] = self.table.osd[cx, cy, w].astype(np.float64) > thr
            elif kind == "of":
                raw[:, f] = self.table.of[cx, cy, w]
        return raw

    def state_features(self, state=None) -> np.ndarray:
        """The 19 x p (standardized) feature matrix of a state (default the current one):
        ``(raw - shift) / scale``, the arithmetic of ``Standardization.apply``."""
        if self.table is None:
            raise InputError("the features of a state need an environment made with observation='features'")
        return (self._raw(self.state if state is None else state) - self._shift) / self._scale

    def _observe(self) -> np.ndarray:
        return self.state.copy() if self.table is None else self.state_features()


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="mothfit.env:ForestEnv", max_episode_steps=MAX_EPISODE_STEPS)
