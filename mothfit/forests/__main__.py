"""``python -m mothfit.forests``: the artificial-forest study (Figs 8-9) (:mod:`mothfit.cli.forests`)."""

from mothfit.cli.forests import run

raise SystemExit(run())
