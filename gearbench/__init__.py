"""gearbench application layer: CLI, pipeline wiring, Rerun views, reports, batch runs.

Imports every other package; nothing imports ``gearbench`` except its own entry points.
"""

from importlib.metadata import PackageNotFoundError, version

from gearbench.errors import GearbenchError, UsageError

try:
    __version__ = version("gearbench")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["GearbenchError", "UsageError", "__version__"]
