"""The one error a user can cause, :class:`InputError` (a one-line message), and :func:`run_cli`.

The library raises :class:`InputError` for every bad input it can name (a file, a field, a
value and what was expected); :func:`run_cli` runs a command line's ``main`` and turns it
into that line on stderr and exit status 2.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable, Sequence

__all__ = ["InputError", "run_cli"]


class InputError(ValueError):
    """Bad input from a user: a one-line message naming the file, field or value.

    Command-line tools turn it into that line on stderr and exit status 2.
    """


def run_cli(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Run a command-line ``main``; an :class:`InputError` becomes one line and exit 2."""
    script = Path(sys.argv[0]) if sys.argv and sys.argv[0] else Path("mothfit")
    # ``python -m mothfit.path`` runs .../mothfit/path.py and ``python -m mothfit.features``
    # .../mothfit/features/__main__.py: name the module, not the file
    if script.stem == "__main__" and script.parent.parent.name == "mothfit":
        prog = f"mothfit.{script.parent.name}"
    elif script.parent.name == "mothfit":
        prog = f"mothfit.{script.stem}"
    else:
        prog = script.name
    try:
        return int(main(argv) or 0)
    except InputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
