"""Processing: integration, spectra, mesh/sideband detection, condition metrics, scoring.

Plain functions over arrays with an ``fs`` keyword (Hz) and ``axis=-1``, after scipy.signal.
Imports numpy, scipy and pandas only: it never opens files, talks to Rerun or runs models.
"""

from processing.errors import ProcessingError, SignalQualityWarning
from processing.features import FEATURE_COLUMNS, Feature, feature_table, validate_feature_table

__all__ = [
    "FEATURE_COLUMNS",
    "Feature",
    "ProcessingError",
    "SignalQualityWarning",
    "feature_table",
    "validate_feature_table",
]
