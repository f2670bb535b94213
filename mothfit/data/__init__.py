"""Trajectories in: the published data folder or tables, the parsed-data cache, the samples.

=============  =================================================================
``mat``        the published ``forest.mat`` and ``moth-N-speed-2.mat`` files
``tables``     the same data as trajectories / obstacles tables (csv or parquet)
``cache``      parsed folders kept on disk, keyed by content
``dataset``    :func:`load_dataset`: a folder -> :class:`Dataset` (rows, forest, grid)
``samples``    :func:`make_samples`: the state-action samples of the MDP (paper section 3)
=============  =================================================================

``python -m mothfit.data`` converts a folder to tables or describes one; ``python -m
mothfit.samples`` writes the samples (:mod:`mothfit.cli`).
"""

from .dataset import (
    ROW_COLUMNS,
    Dataset,
    RawData,
    convert,
    data_format,
    fingerprint,
    load_dataset,
    load_raw,
    real_data_dir,
)
from .mat import TRIAL_FIELDS, load_forest, load_moth, moth_files
from .samples import SAMPLE_COLUMNS, SampleConfig, make_samples, samples_from_dataset
from .tables import TABLE_FORMATS, read_obstacles, read_tables, read_trajectories, write_tables

__all__ = ["ROW_COLUMNS", "Dataset", "load_dataset", "load_raw", "RawData", "data_format", "convert",
    "fingerprint", "real_data_dir", "TRIAL_FIELDS", "load_forest", "load_moth", "moth_files",
    "SAMPLE_COLUMNS", "SampleConfig", "make_samples", "samples_from_dataset", "TABLE_FORMATS", "read_tables",
    "read_trajectories", "read_obstacles", "write_tables"]
