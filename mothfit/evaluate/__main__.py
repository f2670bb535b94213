"""``python -m mothfit.evaluate``: evaluate theta files three ways (:mod:`mothfit.cli.evaluate`)."""

from mothfit.cli.evaluate import run

raise SystemExit(run())
