"""The Gymnasium environment: the paper's MDP, its spaces, its randomness, the checker."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pandas as pd
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from mothfit.core.errors import InputError
from mothfit.data.dataset import DEFAULT_DATA_DIR
from mothfit.env import ENV_ID, MAX_EPISODE_STEPS, ForestEnv
from mothfit.features import Standardization
from mothfit.mdp.kernel import MOVE_DX, MOVE_DY, transition_kernel
from mothfit.world.builder import make_world

TRUE = json.loads((DEFAULT_DATA_DIR / "theta_true.json").read_text())


@pytest.fixture(scope="module")
def world():
    return make_world("experimental", DEFAULT_DATA_DIR)


@pytest.fixture(scope="module")
def feature_env(world):
    return ForestEnv(world=world, observation="features", features=TRUE["names"],
                     standardization=TRUE["standardization"])


def _quiet_check(env):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "not able to test alternative render modes" (no spec)
        check_env(env, skip_render_check=True)


def test_check_env_state_and_features(world, feature_env):
    env = ForestEnv(world=world)
    _quiet_check(env)
    assert env.action_space == gym.spaces.Discrete(19)
    assert tuple(env.observation_space.nvec) == (100, 100, 72, 19)
    _quiet_check(feature_env)
    assert feature_env.observation_space.shape == (19, 6)


def test_registered_with_defaults():
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == MAX_EPISODE_STEPS
    assert env.unwrapped.world.data_dir == str(DEFAULT_DATA_DIR.resolve())
    env.reset(seed=0)
    env.close()
    short = gym.make(ENV_ID, max_episode_steps=5)
    short.reset(seed=1)
    flags = [short.step(9)[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]  # continuing: truncated, never terminated


def test_reset_is_reproducible_and_starts_like_the_simulator(world):
    env = ForestEnv(world=world)
    a = [env.reset(seed=7)[0]] + [env.step(k % 19)[0] for k in range(50)]
    b = [env.reset(seed=7)[0]] + [env.step(k % 19)[0] for k in range(50)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    starts = np.array([env.reset(seed=s)[0] for s in range(400)])
    cells = starts[:, 0] * world.grid.n_y + starts[:, 1]
    assert world.occupancy[cells].min() > 0  # drawn from the data's occupancy
    assert len(np.unique(starts[:, 2])) > 50  # headings spread over the 72 bins
    env.reset(options={"state": (3, 4, 5, 6)})
    assert env.state.tolist() == [3, 4, 5, 6]
    with pytest.raises(InputError, match="options\\['state'\\]"):
        env.reset(options={"state": (100, 0, 0, 0)})


def test_step_is_the_kernel_the_reward_and_the_torus(world):
    env = ForestEnv(world=world)
    P = transition_kernel()
    n = 4000
    counts = np.zeros((4, 72))
    env.reset(seed=3)
    for _ in range(n):
        env.state = np.array([0, 99, 10, 0])  # the corner cell: every move wraps in x or y
        obs, r, term, trunc, info = env.step(4)
        dx, dy = (obs[0] - 0 + 1) % 100 - 1, (obs[1] - 99 + 1) % 100 - 1
        d = [(int(a), int(b)) for a, b in zip(MOVE_DX, MOVE_DY)].index((dx, dy))
        assert info["move"] == "ENWS"[d] and obs[3] == 4 and not term and not trunc
        assert r == world.reward[obs[0], obs[1]]  # the reward of the cell moved into
        counts[d, obs[2]] += 1
    p = P[10, 4]
    assert np.abs(counts / n - p).max() < 4 * np.sqrt(p.max() * (1 - p.max()) / n) + 1e-3
    with pytest.raises(InputError, match="action must be an int in 0..18"):
        env.step(19)


def test_features_observation_is_the_policy_input(feature_env):
    env = feature_env
    std = Standardization.from_dict(TRUE["standardization"])
    obs, _ = env.reset(seed=11)
    for _ in range(20):
        ref = std.apply(env.table.features(env.features, *[np.array([v]) for v in env.state]))[0]
        assert np.array_equal(obs, ref)
        assert env.observation_space.contains(obs)
        obs = env.step(int(np.argmax(obs @ np.array(list(TRUE["theta"].values())))))[0]


def test_other_forests_and_a_users_obstacles(tmp_path):
    art = ForestEnv(forest="code:4")
    assert art.world.kind == "code:4" and art.world.occupancy is None
    art.reset(seed=0)
    art.step(9)
    trees = pd.DataFrame({"x": [0.0, 3.0, 1.5, 6.0], "y": [0.0, 2.0, 5.0, 4.0], "r": [0.1, 0.2, 0.15, 0.1]})
    trees.to_csv(tmp_path / "obstacles.csv", index=False)
    for obstacles in (trees, tmp_path / "obstacles.csv"):
        env = ForestEnv(obstacles=obstacles, observation="features")
        assert env.world.kind == "obstacles" and len(env.world.trees) == 4
        _quiet_check(env)
    (tmp_path / "bad.csv").write_text("x,y,r\n0,0,-1\n")
    with pytest.raises(InputError, match="radius -1.0 must be > 0"):
        ForestEnv(obstacles=tmp_path / "bad.csv")
    with pytest.raises(InputError, match="observation"):
        ForestEnv(observation="pixels")
    with pytest.raises(InputError, match="one of forest=, obstacles= and world="):
        ForestEnv(forest="code:4", obstacles=trees)


def test_render_ansi(world):
    env = ForestEnv(world=world, render_mode="ansi")
    env.reset(seed=0)
    assert env.render().startswith("cell (")


def test_missing_gymnasium_is_one_line_naming_the_extra():
    code = ("import sys; sys.modules['gymnasium'] = None\n"
            "try:\n    import mothfit.env\nexcept ImportError as e:\n    print(e)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "mothfit.env needs gymnasium, the optional extra 'rl' (pip install 'mothfit[rl]')"
