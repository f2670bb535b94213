"""The world a policy flies in: the forest, its grid, its reward, and the one builder of both.

=============  =================================================================
``reward``     the one-step reward of Eqs. (9)-(10): the polynomial f and the reward map
``layouts``    the periodic artificial forests of Figs 8-9 (paper's and code's layouts)
``builder``    :class:`World` and its one builder :func:`make_world`: the experimental
               forest of a data set, an artificial forest, a user's obstacle map; the
               Eq. (11) weights (:class:`DataSource`) and the occupancy, each computed once
               by one rule (``docs/conventions.md``)
=============  =================================================================
"""

from .reward import (PEAK, ALPHA, BETA, F_ZERO, INSIDE_SCALE, SHOULDER, SHOULDER_VALUE, RewardConfig,
    RewardPolynomial, reward_polynomial, reward_map)
from .layouts import (TREE_RADIUS, EXPERIMENTAL_CELL, DEFAULT_REACH, ArtificialForest, artificial_forest,
    tile_trees, block_density)
from .builder import (FOG_EVAL, EVAL_HEADING_STEP, World, DataSource, make_world, eval_headings,
    action_frequencies, empirical_occupancy, parse_forest, world_recipe, world_and_table)

__all__ = ["PEAK", "ALPHA", "BETA", "F_ZERO", "INSIDE_SCALE", "SHOULDER", "SHOULDER_VALUE", "RewardConfig",
    "RewardPolynomial", "reward_polynomial", "reward_map", "TREE_RADIUS", "EXPERIMENTAL_CELL",
    "DEFAULT_REACH", "ArtificialForest", "artificial_forest", "tile_trees", "block_density", "FOG_EVAL",
    "EVAL_HEADING_STEP", "World", "DataSource", "make_world", "eval_headings", "action_frequencies",
    "empirical_occupancy", "parse_forest", "world_recipe", "world_and_table"]
