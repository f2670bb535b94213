"""A design built from a generated conditional-logit problem, for the tests that run the
estimation pipeline (``mothfit.fit.estimation.estimate``) without a data folder.

:class:`GeneratorDesign` has the fields the pipeline reads from a
:class:`mothfit.fit.design.Design`; its standardization reports itself as none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mothfit.mdp.grid import Grid


@dataclass(frozen=True)
class GeneratorStandardization:
    """The standardization record of generated features: none was fitted."""

    def to_dict(self):
        return {"rule": "generator: none"}


@dataclass(frozen=True)
class GeneratorDesign:
    """F, y and the groups of a generated problem, with the provenance a theta.json records."""

    F: np.ndarray
    y: np.ndarray
    names: tuple
    moth: np.ndarray
    trial: np.ndarray
    standardization: object = GeneratorStandardization()
    fingerprint: str = "gen"
    data_dir: str = "<generator>"
    grid: object = Grid(0.0, 2.3, 0.0, 2.3, 10, 10)
