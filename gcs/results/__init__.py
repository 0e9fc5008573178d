"""Results folders: summary statistics over seeds and the files a run writes.

    write_results(out_dir, scenario=scenario_to_dict(s), seeds=[...], partial=False)

Routing results add flows.csv and route_map.png (``write_results(..., flows=, snapshot=)``);
``gcs grid`` adds grid.json, grid.csv and two plots. Layout of each file: docs/results.md.
"""

from gcs.results.document import FORMAT_VERSION, metrics_document
from gcs.results.flows import FLOWS_CSV_COLUMNS, flows_csv
from gcs.results.routing_plots import (
    pdr_vs_rate_png,
    rb_ru_bars_png,
    route_map_png,
    validate_snapshot,
)
from gcs.results.stats import Summary, summarise, t_quantile_975
from gcs.results.table import CoverageTable, coverage_table
from gcs.results.targets import TARGETS_CSV_COLUMNS, targets_csv
from gcs.results.writer import (
    COVERAGE_CSV,
    COVERAGE_PNG,
    FLOWS_CSV,
    METRICS_JSON,
    ROUTE_MAP_PNG,
    TARGETS_CSV,
    VISITS_HEATMAP_PNG,
    VISITS_NPZ,
    write_results,
)

__all__ = [
    "COVERAGE_CSV",
    "COVERAGE_PNG",
    "FLOWS_CSV",
    "FLOWS_CSV_COLUMNS",
    "FORMAT_VERSION",
    "METRICS_JSON",
    "ROUTE_MAP_PNG",
    "TARGETS_CSV",
    "TARGETS_CSV_COLUMNS",
    "VISITS_HEATMAP_PNG",
    "VISITS_NPZ",
    "CoverageTable",
    "Summary",
    "coverage_table",
    "flows_csv",
    "metrics_document",
    "pdr_vs_rate_png",
    "rb_ru_bars_png",
    "route_map_png",
    "summarise",
    "t_quantile_975",
    "targets_csv",
    "validate_snapshot",
    "write_results",
]
