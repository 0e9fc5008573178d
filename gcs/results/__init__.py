"""Results folders: summary statistics over seeds and the files a run writes.

    write_results(out_dir, scenario=scenario_to_dict(s), seeds=[...], partial=False)

Layout of each file: docs/results.md.
"""

from gcs.results.document import FORMAT_VERSION, metrics_document
from gcs.results.stats import Summary, summarise, t_quantile_975
from gcs.results.table import CoverageTable, coverage_table
from gcs.results.writer import (
    COVERAGE_CSV,
    COVERAGE_PNG,
    METRICS_JSON,
    VISITS_HEATMAP_PNG,
    VISITS_NPZ,
    write_results,
)

__all__ = [
    "COVERAGE_CSV",
    "COVERAGE_PNG",
    "FORMAT_VERSION",
    "METRICS_JSON",
    "VISITS_HEATMAP_PNG",
    "VISITS_NPZ",
    "CoverageTable",
    "Summary",
    "coverage_table",
    "metrics_document",
    "summarise",
    "t_quantile_975",
    "write_results",
]
