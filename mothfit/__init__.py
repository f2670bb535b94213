"""mothfit: learn a navigation policy from hawkmoth flight data and refine it for drones.

Implements Zhu, Ataei, Liu, Munk, Daniel & Paschalidis, "Learning from animals: How to
Navigate Complex Terrains" (PLOS Comput. Biol.), with the conventions of the authors'
published analysis (see ``docs/conventions.md``).

The main functions are importable from the package itself (loaded on first use, so that
``import mothfit`` stays cheap)::

    import mothfit
    design = mothfit.load_design(data_dir)            # samples -> standardized features
    cv = mothfit.cross_validate(design.F, design.y)   # the regularization path + CV
    theta = mothfit.load_theta("out/path/theta.json")
"""

from importlib import import_module

__version__ = "0.2.0"

#: Public name -> package that names it.
_API = {
    "load_dataset": "data",
    "make_samples": "data",
    "samples_from_dataset": "data",
    "Grid": "mdp",
    "transition_kernel": "mdp",
    "FEATURES": "features",
    "DEFAULT_FEATURES": "features",
    "FEATURE_SETS": "features",
    "Standardization": "features",
    "state_space_table": "features",
    "table_nbytes": "features",
    "PolicyFeatures": "policy",
    "load_design": "fit",
    "ConditionalLogit": "fit",
    "fit_lambda": "fit",
    "fit_path": "fit",
    "cross_validate": "fit",
    "bootstrap": "fit",
    "standard_errors": "fit",
    "solver_agreement": "fit",
    "ThetaFile": "fit",
    "load_theta": "fit",
    "save_theta": "fit",
    "RewardConfig": "world",
    "reward_map": "world",
    "artificial_forest": "world",
    "World": "world",
    "make_world": "world",
    "reduced_chain": "evaluate",
    "evaluate_policy": "evaluate",
    "refine_policy": "refine",
    "ActorCriticConfig": "refine",
    "run_actor_critic": "refine",
    "compare_in_forest": "forests",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        value = getattr(import_module(f".{_API[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mothfit' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
