"""``python -m mothfit.synthetic``: regenerate the synthetic data set (:mod:`mothfit.cli.synthetic`).

A launcher only: no module imports it, and importing it does nothing.
"""

if __name__ == "__main__":
    from mothfit.cli.synthetic import run

    raise SystemExit(run())
