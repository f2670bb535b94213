"""The command-line options of a sweep: ``--backend``, ``--scheduler``, ``--resume``.

Every command that runs a sweep adds them with :func:`add_backend_options` and turns the
parsed arguments into a :class:`SweepConfig` with :func:`sweep_config`, which checks them
(and that the ``distributed`` extra is installed for ``--backend dask``) before any work::

    add_backend_options(parser)
    args = parser.parse_args(argv)
    config = sweep_config(args)
    table = run_sweep(fn, units, seed=args.seed, store=args.out, **config.kwargs())
"""

from __future__ import annotations

from dataclasses import dataclass

from ..core.errors import InputError
from .backends import CONNECT_TIMEOUT, check_scheduler, import_distributed, parse_local

__all__ = ["SweepConfig", "add_backend_options", "sweep_config", "CLI_BACKENDS"]

#: The choices of ``--backend``.
CLI_BACKENDS = ("loky", "threads", "dask")


@dataclass(frozen=True)
class SweepConfig:
    """Where and how a sweep runs.

    Attributes
    ----------
    backend : {"loky", "threads", "dask", "serial"}
        ``loky``: processes on this machine (default); ``threads``: threads of this process
        (for units that release the GIL: numba, BLAS); ``dask``: a ``dask.distributed``
        cluster; ``serial``: one by one in this process.
    scheduler : str or None
        For ``dask``: a scheduler's address (``tcp://host:8786``) or ``local:N``.
    n_jobs : int or None
        Workers of loky and threads (None: every core); dask's workers are the cluster's.
    resume : bool
        Skip the units the output folder's store holds (see :class:`~mothfit.sweep.SweepStore`).
    """

    backend: str = "loky"
    scheduler: str | None = None
    n_jobs: int | None = None
    resume: bool = False

    def __post_init__(self):
        if self.backend not in CLI_BACKENDS + ("serial",):
            raise InputError(f"--backend must be one of {', '.join(CLI_BACKENDS)}. Got {self.backend!r} instead.")
        if self.scheduler is not None:
            if self.backend != "dask":
                raise InputError(f"--scheduler is for --backend dask (not {self.backend})")
            if not str(self.scheduler).strip():
                raise InputError("--scheduler takes ADDRESS (e.g. tcp://host:8786) or local:N. Got '' instead.")
            parse_local(self.scheduler)
        if self.n_jobs is not None and not (isinstance(self.n_jobs, int) and (self.n_jobs >= 1 or self.n_jobs == -1)):
            raise InputError(f"--n-jobs must be an int >= 1. Got {self.n_jobs!r} instead.")

    def kwargs(self) -> dict:
        """Keyword arguments of :func:`~mothfit.sweep.run_sweep`: backend, scheduler, n_jobs, resume."""
        return {"backend": self.backend, "scheduler": self.scheduler, "n_jobs": self.n_jobs, "resume": self.resume}

    def describe(self) -> str:
        """``loky (2 workers)``, ``dask at tcp://host:8786``, ``dask on a LocalCluster of 2 workers``."""
        if self.backend == "dask":
            n = parse_local(self.scheduler) if self.scheduler else None
            if n is not None:
                return f"dask on a LocalCluster of {n} worker{'s' * (n != 1)}"
            return f"dask at {self.scheduler}" if self.scheduler else "dask (the current client)"
        if self.backend == "serial":
            return "serial"
        if self.n_jobs in (None, -1):
            return f"{self.backend} (every core)"
        return f"{self.backend} ({self.n_jobs} worker{'s' * (self.n_jobs != 1)})"


#: What each backend is, for ``--help``.
_BACKEND_HELP = {"loky": "loky: processes of this machine", "threads": "threads: threads of this process",
                 "dask": "dask: a dask.distributed cluster (--scheduler; needs pip install 'mothfit[distributed]')"}


def add_backend_options(parser, *, resume: bool = True, n_jobs: bool = False, default: str = "loky",
                        default_help: str | None = None) -> None:
    """Add ``--backend``, ``--scheduler`` (and ``--resume``, ``--n-jobs``) to an argparse parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser or argument group
    resume : bool
        Add ``--resume`` (commands with an output folder).
    n_jobs : bool
        Add ``--n-jobs J`` (commands that do not have one already).
    default : {"loky", "threads", "serial"}
        The backend without ``--backend`` (pass the same to :func:`sweep_config`); ``"serial"``
        runs the units in this process, as one (e.g. a simulation on numba's threads).
    default_help : str, optional
        What the default does, for ``--help`` (e.g. "threads sharing the table built here").
    """
    g = parser.add_argument_group("where the units run") if hasattr(parser, "add_argument_group") else parser
    said = [_BACKEND_HELP[b] + (f" (default{': ' + default_help if default_help else ''})" if b == default else "")
            for b in CLI_BACKENDS]
    if default not in CLI_BACKENDS:
        said.insert(0, f"without --backend: {default_help or default}")
    g.add_argument("--backend", choices=CLI_BACKENDS, default=None, help="; ".join(said))
    g.add_argument("--scheduler", default=None, metavar="ADDRESS|local:N",
                   help="for --backend dask (implied by it): a running scheduler's address, e.g. "
                        f"tcp://host:8786 (reached within {CONNECT_TIMEOUT} s, before any work), or local:N to "
                        "start N local worker processes")
    if resume:
        g.add_argument("--resume", action="store_true",
                       help="continue the sweep of the output folder: skip its finished units "
                            "(refused if its parameters differ)")
    if n_jobs:
        g.add_argument("--n-jobs", type=int, default=None, metavar="J",
                       help="workers of loky and threads (default every core)")


def sweep_config(args, *, check_extra: bool = True, default: str = "loky") -> SweepConfig:
    """The :class:`SweepConfig` of parsed arguments (from :func:`add_backend_options`).

    ``--scheduler`` alone implies ``--backend dask``; neither gives ``default``. With
    ``check_extra``, ``--backend dask`` without the ``distributed`` extra installed is refused
    here, before any work, and so is a scheduler's address that cannot be reached (connected
    to and closed: :func:`~mothfit.sweep.backends.check_scheduler`).

    Raises
    ------
    InputError
        One line: ``--scheduler`` with another backend, a bad ``local:N``, ``--backend dask``
        without ``--scheduler`` or without the extra, a scheduler that cannot be reached.
    """
    backend = getattr(args, "backend", None)
    scheduler = getattr(args, "scheduler", None)
    if backend is None:
        backend = "dask" if scheduler is not None else default
    config = SweepConfig(backend=backend, scheduler=scheduler, n_jobs=getattr(args, "n_jobs", None),
                         resume=bool(getattr(args, "resume", False)))
    if backend == "dask":
        if scheduler is None:
            raise InputError("--backend dask needs --scheduler ADDRESS (a running dask scheduler, e.g. "
                             "tcp://host:8786) or --scheduler local:N")
        if check_extra:
            import_distributed()
            check_scheduler(scheduler)
    return config
