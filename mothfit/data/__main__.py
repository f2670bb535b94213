"""``python -m mothfit.data``: convert a data folder to tables, or describe one (:mod:`mothfit.cli.data`)."""

from mothfit.cli.data import run

raise SystemExit(run())
