"""``python -m mothfit.refine``: refine a theta.json (the actor-critic, or the exact optimizer) (:mod:`mothfit.cli.refine`)."""

from mothfit.cli.refine import run

raise SystemExit(run())
