"""Policies in periodic artificial forests: the study of the paper's Figs 8-9.

=============  =================================================================
``compare``    one forest: policies evaluated, the actor-critic's search for its best
``measure``    one forest's measurements: exact, searches, the exact optimum, simulated
``units``      the study cut into units (:class:`ForestPlan`): forest x reward x policy
``study``      :func:`study_forests`: the units through the sweep runner -> tables
=============  =================================================================

The forests themselves are :mod:`mothfit.world.layouts`; ``python -m mothfit.forests`` is the
command line (:mod:`mothfit.cli.forests`).
"""

from .compare import ForestComparison, SearchResult, compare_in_forest, search_best
from .measure import STUDY_SIMULATION, ForestStudy, study_forest
from .study import OPTIMUM_STORE, TABLES, ForestTables, check_study, forest_tables, study_forests
from .units import (
    BEST,
    SEARCH_RUNS,
    SEARCH_TOP,
    ForestPlan,
    ForestUnit,
    OptimumUnit,
    forest_unit,
    optimum_unit,
    parse_range,
)

__all__ = ["ForestComparison", "SearchResult", "search_best", "compare_in_forest",
    "STUDY_SIMULATION", "ForestStudy", "study_forest", "BEST", "SEARCH_RUNS", "SEARCH_TOP", "ForestUnit",
    "OptimumUnit", "ForestPlan", "forest_unit", "optimum_unit", "parse_range", "TABLES", "OPTIMUM_STORE",
    "ForestTables", "forest_tables", "study_forests", "check_study"]
