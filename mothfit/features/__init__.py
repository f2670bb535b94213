"""The features phi(x, u) of the paper: obstacle density, optical flow, history, energy.

Every feature is a function of a state x = (cell centre, heading-bin centre w, previous
action u_prev) and an action u, evaluated for all 19 actions at once; a feature array has
shape (n_states, 19, n_features) (the layout of :mod:`mothfit.policy`). Definitions follow
the published code (``reference-conventions.md`` section 5); the geometry is in
:mod:`mothfit.features.visibility` and its compiled batch kernels in :mod:`mothfit.features.visibility_kernels`.

=================  =========  ==========================================================
name               symbol     definition (raw range)
=================  =========  ==========================================================
OSD                V(x,u)     covered fraction of visual segment u ([0, 1])
OSD(0)             V_0        [V > 0] ({0, 1})
OSD(0.1)           V_0.1      [V > 0.1] ({0, 1})
OSD(0.5)           V_0.5      [V > 0.5] ({0, 1})
OF                 OF(x,u)    sum_x' P(x'|x,u) ||view(x') - view(x)||_2 ([0, 6])
OF(Eq4)            s(u)       the paper's Eq. (4) ratio on the paper's segments (unbounded)
History            h(u)       |u - u_prev| in action-index units, q = 1 ([0, 18])
Energy(linear)     E_1(u)     mean over segment u of |a| / (pi/2) ([0, 1])
Energy(logistic)   E_2(u)     mean of 2 (1 / (1 + exp(-3|a| / (pi/2))) - 1/2) ([0, 1))
Energy             E(u)       mean of exp(-a^2 / (pi/3)^2) ((0, 1])
OSD[paper]         V(x,u)     covered fraction of equal segment u of the paper's pi/2-wide
                              field of view ([0, 1])
OSD[paper](p)      V_p        [V[paper] > p], p = 0, 0.1, 0.5 ({0, 1})
=================  =========  ==========================================================

The default set is the paper's Table 1 set :data:`DEFAULT_FEATURES` on the published code's
geometry (pi-wide field of view, log-spaced segments); :data:`FEATURE_SETS` names it
``"table1"`` beside ``"paper"``, the same model on the paper's geometry (pi/2-wide field of
view, equal segments). A set name may stand wherever feature names are accepted
(:func:`resolve_feature_names`).

Three entry points share one numba core: :func:`states_features` (any states, e.g. one step
of a simulation; :func:`state_features` for a single one), :func:`sample_features` (the data
samples, each at its trial's fog) and :func:`state_space_table` (every state of a forest).

Standardization (:class:`Standardization`) is the published rule: the OSD family minus
0.5; every other feature z-scored with the mean and the standard deviation (ddof = 1) of its
NONZERO values over all samples and actions (zeros are still transformed).

The submodules, one concern each (imports run down this list, never up):

===================  ====================================================================
``registry``         the names, symbols, definitions and named sets; the name checks
``energy``           the three energy profiles of the 19 actions (exact segment means)
``assembly``         features of any states: the kernel call and the (n, 19, p) stacking,
                     Eq. (4), the kernel's nonzero entries
``standardization``  :class:`Standardization`, the published rule
``table``            the state-space table of a forest, and its memory (:func:`table_nbytes`)
``audit``            the feature audit's tables (:func:`audit_table`, :func:`long_table`)
===================  ====================================================================

The command line ``python -m mothfit.features`` (the audit and the raw feature table) is
:mod:`mothfit.cli.features`; its figures are drawn by :mod:`mothfit.core.plotting`.
"""

from .assembly import EQ4_EPS, sample_features, state_features, states_features
from .audit import audit_table, long_table
from .energy import ENERGY_GAUSS_WIDTH, ENERGY_LOGISTIC_SLOPE, energy_profiles
from .registry import (
    DEFAULT_FEATURES,
    FEATURE_NAMES,
    FEATURE_SETS,
    FEATURES,
    OSD_FAMILY,
    OSD_SHIFT,
    STRAIGHT_ACTION,
    FeatureSpec,
    check_names,
    resolve_feature_names,
)
from .standardization import Standardization
from .table import StateSpaceTable, state_space_table, table_nbytes

__all__ = [
    "FeatureSpec",
    "FEATURES",
    "FEATURE_NAMES",
    "DEFAULT_FEATURES",
    "FEATURE_SETS",
    "OSD_FAMILY",
    "STRAIGHT_ACTION",
    "OSD_SHIFT",
    "EQ4_EPS",
    "ENERGY_LOGISTIC_SLOPE",
    "ENERGY_GAUSS_WIDTH",
    "resolve_feature_names",
    "check_names",
    "energy_profiles",
    "states_features",
    "state_features",
    "sample_features",
    "Standardization",
    "StateSpaceTable",
    "state_space_table",
    "table_nbytes",
    "audit_table",
    "long_table",
]
