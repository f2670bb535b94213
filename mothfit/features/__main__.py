"""``python -m mothfit.features``: the feature audit and the raw feature table (:mod:`mothfit.cli.features`)."""

from mothfit.cli.features import run

raise SystemExit(run())
