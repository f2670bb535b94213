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

from .builder import (
    EVAL_HEADING_STEP,
    FOG_EVAL,
    DataSource,
    World,
    action_frequencies,
    empirical_occupancy,
    eval_headings,
    make_world,
    parse_forest,
    world_and_table,
    world_recipe,
)
from .layouts import (
    DEFAULT_REACH,
    EXPERIMENTAL_CELL,
    TREE_RADIUS,
    ArtificialForest,
    artificial_forest,
    block_density,
    tile_trees,
)
from .reward import (
    ALPHA,
    BETA,
    F_ZERO,
    INSIDE_SCALE,
    PEAK,
    SHOULDER,
    SHOULDER_VALUE,
    RewardConfig,
    RewardPolynomial,
    reward_map,
    reward_polynomial,
)

__all__ = ["PEAK", "ALPHA", "BETA", "F_ZERO", "INSIDE_SCALE", "SHOULDER", "SHOULDER_VALUE", "RewardConfig",
    "RewardPolynomial", "reward_polynomial", "reward_map", "TREE_RADIUS", "EXPERIMENTAL_CELL",
    "DEFAULT_REACH", "ArtificialForest", "artificial_forest", "tile_trees", "block_density", "FOG_EVAL",
    "EVAL_HEADING_STEP", "World", "DataSource", "make_world", "eval_headings", "action_frequencies",
    "empirical_occupancy", "parse_forest", "world_recipe", "world_and_table"]
