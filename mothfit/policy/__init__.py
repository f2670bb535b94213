"""The Boltzmann policy mu(u | x; theta) of Eq. (2), and its compiled form over a forest's states.

``boltzmann`` is the policy on a feature array (n, 19, p): scores, log mu, mu and the
centred features psi of Eq. (8). ``compiled`` is :class:`PolicyFeatures`, the policy's
scores over a state-space table, with the compiled helpers every user of it shares (the
reduced chain, the exact gradient, the simulation, the actor-critic): a feature's raw value
(:func:`raw_feature`), the scores of a heading (:func:`heading_base`, :func:`linear_base`),
a row of mu (:func:`policy_row`), a draw from a cumulative row (:func:`draw`). ``kms``
holds History's sums over actions by the r^|u - u'| recursions.
"""

from .boltzmann import compatible_features, log_policy, policy, scores
from .compiled import (
    KIND_ENERGY,
    KIND_HISTORY,
    KIND_OF,
    KIND_OSD,
    KIND_OSD_THRESHOLD,
    PolicyFeatures,
    draw,
    heading_base,
    history_terms,
    linear_base,
    policy_row,
    raw_feature,
    score_terms,
)
from .kms import KMS_SPAN, history_ratio, kms_moments, kms_product

__all__ = ["scores", "log_policy", "policy", "compatible_features", "KIND_OSD", "KIND_OSD_THRESHOLD",
    "KIND_OF", "KIND_HISTORY", "KIND_ENERGY", "PolicyFeatures", "raw_feature", "history_terms",
    "score_terms", "linear_base", "policy_row", "heading_base", "draw", "KMS_SPAN", "history_ratio",
    "kms_product", "kms_moments"]
