"""What every stage shares: the user's error, outputs written whole, checks before the work.

=============  =================================================================
``errors``     :class:`InputError`: a one-line message naming the file, field or value
``files``      atomic outputs (:func:`atomic_path`, :func:`write_table`, :func:`write_json`),
               the output checks made before any work (:func:`prepare_output_dir`)
``memory``     :func:`check_memory` before a large allocation; ``--max-memory SIZE``
``reporting``  :func:`progress`: periodic lines on stderr
``numbers``    :func:`log_spaced`: the method's grids, the same bits on every CPU
``plotting``   the figures' one style (imported on use: ``from mothfit.core import plotting``)
=============  =================================================================

It imports nothing else of mothfit: every other package stands on it.
"""

from .errors import InputError, run_cli
from .files import (
    atomic_path,
    json_default,
    prepare_output_dir,
    prepare_output_file,
    read_table,
    write_json,
    write_table,
)
from .memory import (
    add_max_memory_option,
    available_memory,
    check_memory,
    format_size,
    parse_size,
)
from .numbers import log_spaced
from .reporting import progress

__all__ = ["InputError", "run_cli", "atomic_path", "write_table", "read_table", "write_json", "json_default",
    "prepare_output_dir", "prepare_output_file", "parse_size", "format_size", "available_memory",
    "check_memory", "add_max_memory_option", "progress", "log_spaced"]
