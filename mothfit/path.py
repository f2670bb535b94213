"""``python -m mothfit.path``: the regularization path, cross-validation and theta.json (:mod:`mothfit.cli.path`).

A launcher only: no module imports it, and importing it does nothing.
"""

if __name__ == "__main__":
    from mothfit.cli.path import run

    raise SystemExit(run())
