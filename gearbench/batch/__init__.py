"""Batch diagnosis and model sweeps over many runs, in-process or on Dask.

- :func:`analyze_batch`: recordings -> one hive-partitioned Parquet feature dataset;
- :func:`sweep_batch`: a TOML grid of model runs -> the same kind of dataset;
- :func:`read_dataset`, :func:`open_dataset`: read it back (pandas / pyarrow);
- :func:`trend_table`, :func:`write_trend_html`, :func:`write_trend_rrd`: the fleet trend
  view (HTML page, Rerun recording).

``docs/batch.md`` describes the dataset layout, keys and executors.
"""

from gearbench.batch.analyze import AnalyzeOptions, analyze_batch
from gearbench.batch.dataset import done_keys, open_dataset, read_dataset
from gearbench.batch.executors import ExecutorSpec, open_pool
from gearbench.batch.runner import BatchSummary, Failure
from gearbench.batch.sweep import sweep_batch
from gearbench.batch.trend import trend_table, write_trend_html, write_trend_rrd

__all__ = [
    "AnalyzeOptions",
    "BatchSummary",
    "ExecutorSpec",
    "Failure",
    "analyze_batch",
    "done_keys",
    "open_dataset",
    "open_pool",
    "read_dataset",
    "sweep_batch",
    "trend_table",
    "write_trend_html",
    "write_trend_rrd",
]
