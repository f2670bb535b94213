"""``python -m mothfit.samples``: the state-action samples of a data folder (:mod:`mothfit.cli.samples`).

A launcher only: no module imports it, and importing it does nothing.
"""

if __name__ == "__main__":
    from mothfit.cli.samples import run

    raise SystemExit(run())
