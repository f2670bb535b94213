"""The exact optimizer's options as the tools and scripts take them.

:func:`fence_options` adds ``--fence``, ``--max-condition``, ``--barrier-mu0``,
``--newton-switch``, ``--restart-tol`` and ``--hold-margin`` to a parser; :func:`fence_config`
turns them into checked :class:`~mothfit.refine.optimize.OptimizeConfig` fields;
:func:`bound` reads ``--bound``. Every bad value is one :class:`InputError` naming the option.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError

__all__ = ["fence_options", "fence_config", "bound", "number_or_none"]


def fence_options(p, prefix: str = "") -> None:
    """``--fence barrier|hold|reject|none``, ``--max-condition K``, ``--barrier-mu0 MU``,
    ``--newton-switch F|none``, ``--restart-tol F|none`` and ``--hold-margin M`` of the exact
    optimizer."""
    from ..refine.held_fence import HOLD_MARGIN
    from ..refine.optimize import BARRIER_MU0, BARRIER_MU_MIN, FENCES, MAX_CONDITION, NEWTON_SWITCH, RESTART_TOL

    p.add_argument("--fence", choices=(*FENCES, "none"), default=None,
                   help=f"{prefix}how the exact optimizer keeps the chain's conditioning below "
                        f"--max-condition: hold (default; the barrier's first stage, then SQP steps "
                        f"holding it --hold-margin inside, KKT certificate), barrier (a log barrier, KKT "
                        f"certificate), reject (points beyond it rejected) or none (every J trusted)")
    p.add_argument("--max-condition", default=None, metavar="K",
                   help=f"{prefix}the fence on the reduced chain's conditioning (default {MAX_CONDITION:.0e})")
    p.add_argument("--barrier-mu0", default=None, metavar="MU",
                   help=f"{prefix}the barrier's first weight, divided by 10 each stage down to "
                        f"{BARRIER_MU_MIN:.0e} (default {BARRIER_MU0:.0e})")
    p.add_argument("--newton-switch", default=None, metavar="F|none",
                   help=f"{prefix}L-BFGS-B hands over to projected Newton steps when an iteration gains "
                        f"less than F (relative, e.g. {NEWTON_SWITCH:.0e}); none (default): L-BFGS-B alone")
    p.add_argument("--restart-tol", default=None, metavar="F|none",
                   help=f"{prefix}L-BFGS-B starts again with an empty memory when an iteration gains less than "
                        f"F (relative; default {RESTART_TOL:.0e}) or its line search fails; none: "
                        f"one run per barrier stage")
    p.add_argument("--hold-margin", default=None, metavar="M",
                   help=f"{prefix}with --fence hold: the fence is held at log(--max-condition) - M "
                        f"(default {HOLD_MARGIN:g})")


def fence_config(fence: str | None, max_condition, barrier_mu0=None, newton_switch=None, restart_tol=None,
                 hold_margin=None) -> dict:
    """``OptimizeConfig`` fields from ``--fence`` / ``--max-condition`` / ``--barrier-mu0`` /
    ``--newton-switch`` / ``--restart-tol`` / ``--hold-margin`` (one-line errors)."""
    gains = {name: number_or_none(text, name.replace("_", "-"), lambda v: 0 < v < 1, "a number in (0, 1)")
             for name, text in (("newton_switch", newton_switch), ("restart_tol", restart_tol)) if text is not None}
    extra = {}
    if hold_margin is not None:
        if fence not in (None, "hold"):
            raise InputError(f"--hold-margin has no effect with --fence {fence}")
        try:
            m = float(hold_margin)
        except ValueError:
            m = float("nan")
        if not (np.isfinite(m) and m > 0):
            raise InputError(f"--hold-margin must be a number > 0. Got {hold_margin!r} instead.")
        extra["hold_margin"] = m
    return {**_fence_fields(fence, max_condition, barrier_mu0), **gains, **extra}


def number_or_none(text: str, option: str, valid, expected: str) -> float | None:
    """``--option``: a number for which ``valid`` holds, or None for ``none`` (one-line error)."""
    if str(text).strip().lower() == "none":
        return None
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not valid(v):
        raise InputError(f"--{option} must be {expected} or 'none'. Got {text!r} instead.")
    return v


def _fence_fields(fence: str | None, max_condition, barrier_mu0) -> dict:
    from ..refine.optimize import BARRIER_MU_MIN, DEFAULT_FENCE, MAX_CONDITION

    fence = DEFAULT_FENCE if fence is None else fence
    if fence not in ("barrier", "hold") and barrier_mu0 is not None:
        raise InputError(f"--barrier-mu0 has no effect with --fence {fence}")
    if fence == "none":
        if max_condition is not None:
            raise InputError("--max-condition has no effect with --fence none")
        return {"max_condition": None}
    extra = {}
    if barrier_mu0 is not None:
        try:
            mu0 = float(barrier_mu0)
        except ValueError:
            mu0 = float("nan")
        if not (np.isfinite(mu0) and mu0 >= BARRIER_MU_MIN):
            raise InputError(f"--barrier-mu0 must be a number >= {BARRIER_MU_MIN:g}. Got {barrier_mu0!r} instead.")
        extra["barrier_mu0"] = mu0
    try:
        k = MAX_CONDITION if max_condition is None else float(max_condition)
    except ValueError:
        k = float("nan")
    if not (np.isfinite(k) and k > 1):
        raise InputError(f"--max-condition must be a number > 1. Got {max_condition!r} instead.")
    return {"fence": fence, "max_condition": k, **extra}


def bound(text: str) -> float | None:
    """``--bound``: a number > 0, or None for ``none``."""
    return number_or_none(text, "bound", lambda v: np.isfinite(v) and v > 0, "a number > 0")
