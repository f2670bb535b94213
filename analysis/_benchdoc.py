"""Keep benchmark results in docs/benchmarks.md, one section per benchmark script.

Each ``analysis/bench_*.py`` calls :func:`update_section` with its name and a markdown body;
the section between ``<!-- bench:NAME -->`` and ``<!-- /bench:NAME -->`` is replaced (or
appended), so scripts never overwrite each other's results.

The marked-section mechanism itself (:func:`replace_section`, :func:`write_section`,
:func:`read_section`, for any marker prefix) is shared with docs/reproduction.md, whose
sections (``<!-- repro:NAME -->``) ``analysis/_reprodoc.py`` writes.
"""

from __future__ import annotations

import os
import platform
import re
from pathlib import Path

DOC = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"

HEADER = """# Benchmarks

Each section is written by the script named in it (`python analysis/bench_*.py`); numbers
are wall-clock seconds measured in one run of that script on the machine it names.
"""


def machine() -> str:
    """One line describing this machine (cpu model, cores, memory, python, numpy)."""
    import numpy as np

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        kb = int(Path("/proc/meminfo").read_text().split()[1])
        mem = f", {kb / 2**20:.0f} GiB RAM"
    except (OSError, ValueError, IndexError):
        pass
    return (f"{cpu}, {os.cpu_count()} cores{mem}; Python {platform.python_version()}, "
            f"numpy {np.__version__}")


def _pattern(prefix: str, name: str) -> re.Pattern:
    return re.compile(rf"<!-- {re.escape(prefix)}:{re.escape(name)} -->\n?(.*?)\n?"
                      rf"<!-- /{re.escape(prefix)}:{re.escape(name)} -->", re.S)


def replace_section(text: str, prefix: str, name: str, body: str) -> str:
    """``text`` with the section ``<!-- PREFIX:NAME -->`` ... ``<!-- /PREFIX:NAME -->`` set to
    ``body`` (stripped); appended at the end when the markers are absent."""
    block = f"<!-- {prefix}:{name} -->\n{body.strip()}\n<!-- /{prefix}:{name} -->"
    pattern = _pattern(prefix, name)
    if pattern.search(text):
        return pattern.sub(lambda _: block, text, count=1)
    return text.rstrip() + "\n\n" + block + "\n"


def read_section(text: str, prefix: str, name: str) -> str | None:
    """The body of the section ``PREFIX:NAME`` of ``text`` (stripped), or None if absent."""
    m = _pattern(prefix, name).search(text)
    return None if m is None else m.group(1).strip()


def section_names(text: str, prefix: str) -> list[str]:
    """Names of the ``PREFIX:NAME`` sections of ``text``, in order."""
    return re.findall(rf"<!-- {re.escape(prefix)}:([\w.-]+) -->", text)


def write_section(doc: Path, prefix: str, name: str, body: str, header: str = "") -> Path:
    """Replace the section ``PREFIX:NAME`` of the file ``doc`` with ``body`` (atomic rename);
    a missing file starts as ``header``."""
    doc = Path(doc)
    doc.parent.mkdir(parents=True, exist_ok=True)
    text = doc.read_text() if doc.exists() else header
    tmp = doc.with_suffix(doc.suffix + ".tmp")
    tmp.write_text(replace_section(text, prefix, name, body))
    os.replace(tmp, doc)
    return doc


def update_section(name: str, body: str, doc: Path = DOC) -> Path:
    """Replace the section ``name`` of docs/benchmarks.md with ``body`` (markdown)."""
    return write_section(doc, "bench", name, body, HEADER)
