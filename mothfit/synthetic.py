"""The synthetic default data set (generator to follow in the next commit)."""

from __future__ import annotations

from pathlib import Path

#: The embedded synthetic data set: ``data/synthetic`` of the repository.
DEFAULT_DATA_DIR: Path = Path(__file__).resolve().parent.parent / "data" / "synthetic"
