"""flows.csv: columns, row order, number formatting, and write_results with and without it."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from gcs.metrics import FlowRow
from gcs.results import FLOWS_CSV, FLOWS_CSV_COLUMNS, METRICS_JSON, flows_csv, write_results
from tests.gcs.test_writer import TINY_SCENARIO, run_seed

HEADER = (
    "seed,flow_id,started_s,generated,delivered,dropped_ttl,dropped_no_route,dropped_queue,"
    "dropped_link,in_flight,pdr,route_breaks,route_up_time_pct,route_length_hops,"
    "route_switches,discoveries,delay_mean_s,delay_p95_s,first_route_up_s"
)


def row(flow_id: int, pdr: float = 80.0, first_up: float = 60.0) -> FlowRow:
    return FlowRow(
        flow_id=flow_id,
        started_s=50.0,
        generated=100,
        delivered=80,
        dropped_ttl=10,
        dropped_no_route=5,
        dropped_queue=2,
        dropped_link=2,
        in_flight=1,
        pdr=pdr,
        route_breaks=1,
        route_up_time_pct=90.0,
        route_length_hops=280.0 / 90.0,
        route_switches=1,
        discoveries=1,
        delay_mean_s=0.04,
        delay_p95_s=0.09,
        first_route_up_s=first_up,
    )


def test_columns_rows_and_formatting() -> None:
    text = flows_csv([(2, [row(9, pdr=math.nan, first_up=math.nan)]), (1, [row(9), row(5)])])
    lines = text.splitlines()
    assert lines[0] == HEADER == ",".join(FLOWS_CSV_COLUMNS)
    # Sorted by seed, then flow; ints as ints, floats as repr, NaN empty.
    assert lines[1] == "1,5,50.0,100,80,10,5,2,2,1,80.0,1,90.0,3.111111111111111,1,1,0.04,0.09,60.0"
    assert lines[2].startswith("1,9,")
    assert lines[3] == "2,9,50.0,100,80,10,5,2,2,1,,1,90.0,3.111111111111111,1,1,0.04,0.09,"
    assert len(lines) == 4 and text.endswith("\n")
    assert float(lines[1].split(",")[13]) == 280.0 / 90.0  # round trip is exact


def test_no_rows_is_a_header_only() -> None:
    assert flows_csv([]) == HEADER + "\n"
    assert flows_csv([(1, [])]) == HEADER + "\n"


def test_duplicates_are_refused() -> None:
    with pytest.raises(ValueError, match="duplicate seed"):
        flows_csv([(1, [row(5)]), (1, [row(9)])])
    with pytest.raises(ValueError, match="duplicate flow"):
        flows_csv([(1, [row(5), row(5)])])


def test_write_results_writes_flows_csv_only_when_given(tmp_path: Path) -> None:
    seeds = [run_seed(1), run_seed(2)]
    write_results(tmp_path / "plain", scenario=TINY_SCENARIO, seeds=seeds, partial=False)
    assert not (tmp_path / "plain" / FLOWS_CSV).exists()
    out = write_results(
        tmp_path / "flows",
        scenario=TINY_SCENARIO,
        seeds=seeds,
        partial=False,
        flows=[(1, [row(5)]), (2, [])],
    )
    with (out / FLOWS_CSV).open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["seed"], r["flow_id"], r["pdr"]) for r in rows] == [("1", "5", "80.0")]
    assert (out / METRICS_JSON).read_text() == (tmp_path / "plain" / METRICS_JSON).read_text()


def test_a_bad_flows_argument_writes_nothing(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="duplicate"):
        write_results(
            tmp_path, scenario=TINY_SCENARIO, seeds=[], partial=False, flows=[(1, []), (1, [])]
        )
    assert list(tmp_path.iterdir()) == []
