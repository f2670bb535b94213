"""Keep benchmark results in docs/benchmarks.md, one section per benchmark script.

Each ``analysis/bench_*.py`` calls :func:`update_section` with its name and a markdown body;
the section between ``<!-- bench:NAME -->`` and ``<!-- /bench:NAME -->`` is replaced (or
appended), so scripts never overwrite each other's results.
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


def update_section(name: str, body: str, doc: Path = DOC) -> Path:
    """Replace the section ``name`` of docs/benchmarks.md with ``body`` (markdown)."""
    doc.parent.mkdir(parents=True, exist_ok=True)
    text = doc.read_text() if doc.exists() else HEADER
    block = f"<!-- bench:{name} -->\n{body.strip()}\n<!-- /bench:{name} -->"
    pattern = re.compile(rf"<!-- bench:{re.escape(name)} -->.*?<!-- /bench:{re.escape(name)} -->", re.S)
    text = pattern.sub(lambda _: block, text) if pattern.search(text) else text.rstrip() + "\n\n" + block + "\n"
    tmp = doc.with_suffix(".md.tmp")
    tmp.write_text(text)
    os.replace(tmp, doc)
    return doc
