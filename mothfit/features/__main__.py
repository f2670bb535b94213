"""python -m mothfit.features: the command line lives in mothfit.cli.features."""
from mothfit.cli.features import run

raise SystemExit(run())
