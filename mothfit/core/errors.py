"""The one error a user can cause, :class:`InputError` (a one-line message), and :func:`run_cli`.

The library raises :class:`InputError` for every bad input it can name (a file, a field, a
value and what was expected); :func:`run_cli` runs a command line's ``main`` and turns it
into that line on stderr and exit status 2. Inside :func:`run_cli` every warning is one line
too, ``mothfit.X: warning: ...``, without the source line Python prints (:func:`warnings_as_lines`).

A run of :func:`run_cli` is a :class:`CommandRun`: the output checks and the sweeps' stores
tell it what they set up (a folder made, a lock, a store), so that a run failing before its
work takes all of it back, and a Ctrl-C (exit status 130) is one line saying how far the run
got and the ``--resume`` command that continues it.
"""

from __future__ import annotations

import shlex
import sys
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Sequence

__all__ = ["InputError", "run_cli", "warnings_as_lines", "CommandRun", "SweepProgress"]


class InputError(ValueError):
    """Bad input from a user: a one-line message naming the file, field or value.

    Command-line tools turn it into that line on stderr and exit status 2.
    """


@contextmanager
def warnings_as_lines(prog: str) -> Iterator[None]:
    """Inside, every warning shown is one line ``prog: warning: <message>`` on stderr.

    Python's own display is two lines (``file:line: Category: message`` and the source line
    of the call); a command line's user gets the message alone, in the voice of its error
    lines. Which warnings are shown (the filters) is left as it is; both are restored after.
    """
    def show(message, category, filename, lineno, file=None, line=None) -> None:
        text = " ".join(str(message).split("\n")).strip()
        print(f"{prog}: warning: {text}", file=sys.stderr if file is None else file, flush=True)

    with warnings.catch_warnings():
        warnings.showwarning = show
        yield


def run_cli(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Run a command-line ``main``; an :class:`InputError` becomes one line and exit 2, and
    every warning one line (:func:`warnings_as_lines`). It runs as a :class:`CommandRun`: a
    failure takes back what the run set up before its work, and a Ctrl-C is one line
    (:meth:`CommandRun.interrupted`) and exit status 130."""
    script = Path(sys.argv[0]) if sys.argv and sys.argv[0] else Path("mothfit")
    # ``python -m mothfit.path`` runs .../mothfit/path.py and ``python -m mothfit.features``
    # .../mothfit/features/__main__.py: name the module, not the file
    if script.stem == "__main__" and script.parent.parent.name == "mothfit":
        prog = f"mothfit.{script.parent.name}"
    elif script.parent.name == "mothfit":
        prog = f"mothfit.{script.stem}"
    else:
        prog = script.name
    run = CommandRun()  # takes back what a run failing before its work set up (issue 28)
    try:
        with run, warnings_as_lines(prog):
            return int(main(argv) or 0)
    except InputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    # ---- Ctrl-C (issue 28): one line, how far the run got and how to continue it; exit 130 ----
    except KeyboardInterrupt:
        print(f"{prog}: {run.interrupted(prog, argv)}", file=sys.stderr, flush=True)
        return 130
    # ---- end of Ctrl-C ----


# ---- the run of a command line (issue 28): what it set up, taken back on a failure ------------

@dataclass
class SweepProgress:
    """How far a sweep of a run got: ``done`` of ``total`` units of ``name`` (those in its store too)."""

    name: str
    total: int
    done: int
    store: Path | None = None


class CommandRun:
    """What one run of a command line set up in its output folders (``with CommandRun(): main()``).

    The output checks (:func:`mothfit.core.files.claim_output_dir`) and the sweeps' stores
    (:class:`mothfit.sweep.SweepStore`) of the run inside report to :meth:`current`: what to
    take back if the run fails (:meth:`on_failure`: e.g. remove a folder it made, still
    empty), what to release when it ends (:meth:`on_exit`: a folder's lock) and each sweep's
    progress (:meth:`track`), which :meth:`interrupted` reports after a Ctrl-C. Outside a run
    (a library call) :meth:`current` is None and nothing is recorded.
    """

    _current: CommandRun | None = None

    def __init__(self) -> None:
        self._failure: list[Callable[[], None]] = []
        self._exit: list[Callable[[], None]] = []
        self.sweeps: list[SweepProgress] = []
        self._outer: CommandRun | None = None

    @staticmethod
    def current() -> CommandRun | None:
        """The run of the command line this code runs in, or None."""
        return CommandRun._current

    def on_failure(self, undo: Callable[[], None]) -> None:
        """Call ``undo`` if the run ends by an exception (the last registered first)."""
        self._failure.append(undo)

    def on_exit(self, release: Callable[[], None]) -> None:
        """Call ``release`` when the run ends, however it ends."""
        self._exit.append(release)

    def track(self, name: str, total: int, done: int, store: Path | None) -> SweepProgress:
        """A sweep of ``total`` units starts with ``done`` of them in its ``store``; its progress."""
        self.sweeps.append(SweepProgress(name, int(total), int(done), store))
        return self.sweeps[-1]

    def __enter__(self) -> CommandRun:
        self._outer, CommandRun._current = CommandRun._current, self
        return self

    def __exit__(self, kind, exc, tb) -> None:
        try:
            if kind is not None:
                self._call(self._failure)
        finally:
            self._call(self._exit)
            CommandRun._current = self._outer

    @staticmethod
    def _call(fns: list[Callable[[], None]]) -> None:
        while fns:
            try:
                fns.pop()()
            except OSError:  # a file already gone or not ours to remove: leave it
                pass

    def interrupted(self, prog: str, argv: Sequence[str] | None) -> str:
        """The line of a Ctrl-C: how far the run got; the ``--resume`` command when a store keeps units."""
        far = ""
        if self.sweeps:
            s = self.sweeps[-1]
            far = f" after {s.done} of {s.total} units of {s.name!r}"
        if not any(s.store is not None and s.done > 0 for s in self.sweeps):
            return f"interrupted{far}; nothing to continue (run it again)"
        args = list(sys.argv[1:] if argv is None else argv)
        command = f"python -m {prog}" if prog.startswith("mothfit.") else prog
        again = args + ["--resume"] * ("--resume" not in args)
        return f"interrupted{far}; continue with: {command} {shlex.join(again)}"
