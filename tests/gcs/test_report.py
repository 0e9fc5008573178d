"""``gcs report``: the figures and report.md of synthetic sweep folders with known numbers."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import matplotlib.image
import pytest

from gcs.cli import main
from gcs.report import REPORT_DIR, REPORT_MD, ReportError, make_report
from gcs.report.aggregate import Cell
from gcs.report.load import load_sweep
from gcs.report.markdown import fmt_cell
from tests.gcs.sweep_folder import RunRow, write_sweep

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SCHEMES = ("tc-pipe", "pipe", "aodv")
T_2 = 4.303  # t(0.975, 2): three seeds


def coverage(seed: int, scheme_index: int) -> list[tuple[float, float]]:
    """A run's coverage.csv rows: linear growth, 0 to 100 s every 10 s."""
    return [(float(t), (1 + scheme_index) * 0.1 * t + seed) for t in range(0, 101, 10)]


def rows(failure_fractions: tuple[float, ...] = (0.0,)) -> list[RunRow]:
    """Three schemes x rates 1 and 2 x seeds 1-3; PDR 80/90/100 for tc-pipe at 1 Mbit/s."""
    out = []
    for i, scheme in enumerate(SCHEMES):
        for rate in (1.0, 2.0):
            for ff in failure_fractions:
                for seed in (1, 2, 3):
                    pdr = 70.0 + 10.0 * seed - 10.0 * i - 5.0 * (rate - 1.0) - 10.0 * ff
                    metrics: dict[str, float | None] = {
                        "pdr": pdr,
                        "route_breaks": float(i),
                        "route_up_time": 95.0 - seed,
                        "route_length": 2.0 + 0.5 * i,
                        "coverage": 40.0 + seed,
                        "fairness": 0.5,
                        "bs_connected": 100.0,
                    }
                    run = RunRow(scheme, rate, seed, metrics, failure_fraction=ff)
                    run.coverage = coverage(seed, i)
                    out.append(run)
    return out


def pngs(root: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((root / REPORT_DIR).glob("*.png"))}


def table_row(text: str, heading: str, first: str) -> list[str]:
    """The cells of the row starting ``| first |`` in the first table under ``### heading``."""
    section = text.split(f"### {heading}\n", 1)[1].split("\n### ", 1)[0]
    for line in section.splitlines():
        if line.startswith(f"| {first} |"):
            return [c.strip() for c in line.strip("|").split("|")]
    raise AssertionError(f"no row {first!r} under {heading!r}")


# --- numbers ------------------------------------------------------------------------------


def test_cell_format() -> None:
    assert fmt_cell(Cell(90.0, T_2 * 10.0 / math.sqrt(3.0), 3)) == "90 ± 24.8 (n 3)"
    assert fmt_cell(Cell(3.2, 1.3e-15, 3)) == "3.2 ± 0 (n 3)"  # float noise, not a CI
    assert fmt_cell(Cell(0.2, 0.2484, 3)) == "0.2 ± 0.248 (n 3)"
    assert fmt_cell(Cell(50.0, 0.0, 1)) == "50 (n 1)"
    assert fmt_cell(Cell(math.nan, math.nan, 0)) == "–"


def test_tables_hold_means_and_cis_computed_from_runs_csv(tmp_path: Path) -> None:
    data = rows()
    # An aodv seed without PDR (empty cell) and a partial run: neither enters the numbers.
    aodv = next(r for r in data if r.scheme == "aodv" and r.rate_mbps == 1.0 and r.seed == 3)
    aodv.metrics["pdr"] = None
    data.append(RunRow("aodv", 1.0, 4, {"pdr": 0.0}, status="partial", coverage=coverage(4, 2)))
    root = write_sweep(tmp_path / "sweep", data)
    text = make_report(root).read_text()
    title = "PDR, C1, 30 UAVs at 20 m/s"
    # tc-pipe at 1 Mbit/s: 80, 90, 100 -> mean 90, s = 10, CI = 4.303 * 10 / sqrt(3) = 24.8.
    assert table_row(text, title, "tc-pipe") == [
        "tc-pipe", "90 ± 24.8 (n 3)", "85 ± 24.8 (n 3)",
    ]  # fmt: skip
    assert table_row(text, title, "aodv")[1] == "65 ± 63.5 (n 2)"  # 60, 70: t(1) = 12.706
    routing = table_row(text, "Route length, Rb and Ru, C1, 30 UAVs at 20 m/s", "pipe")
    assert routing == ["pipe", "1", "2.5 ± 0 (n 3)", "1 ± 0 (n 3)", "93 ± 2.48 (n 3)"]
    cvf = table_row(text, "Cv and F, C1, 30 UAVs at 20 m/s", "aodv")
    assert cvf[:3] == ["aodv", "1", "42 ± 2.48 (n 3)"]  # 41, 42, 43; the partial run left out
    # Coverage at t = 100 s: mean over tc-pipe's 6 runs of 0.1 * 100 + seed -> 10 + 2 = 12.
    cov = table_row(text, "Coverage against time, C1, 30 UAVs at 20 m/s", "tc-pipe")
    assert cov[:2] == ["tc-pipe", "6"]
    assert cov[-1] == "12"
    assert cov[2] == "4"  # t = 20 s: 0.1 * 20 + 2
    assert "- runs: 19 planned (6 points), 19 with a result (ok 18, partial 1), 0 without" in text
    assert "**Partial sweep**" in text


def test_summary_csv_is_not_read(tmp_path: Path) -> None:
    root = write_sweep(tmp_path / "sweep", rows())
    (root / "summary.csv").write_text("point,n,pdr_mean\nnonsense,1,5\n")
    text = make_report(root).read_text()
    assert table_row(text, "PDR, C1, 30 UAVs at 20 m/s", "tc-pipe")[1] == "90 ± 24.8 (n 3)"


# --- figures ------------------------------------------------------------------------------


def test_every_figure_is_a_png_embedded_in_report_md(tmp_path: Path) -> None:
    root = write_sweep(tmp_path / "sweep", rows((0.0, 0.2, 0.3)))
    text = make_report(root).read_text()
    names = set(pngs(root))
    settings = ["C1-30uav-20mps-fail0", "C1-30uav-20mps-fail20", "C1-30uav-20mps-fail30"]
    expected = {
        f"{kind}-{s}.png"
        for kind in ("pdr_vs_rate", "routing_bars", "coverage_time", "coverage_bars")
        for s in settings
    } | {"failure-C1-30uav-20mps-1Mbps.png", "failure-C1-30uav-20mps-2Mbps.png"}
    assert names == expected
    for name in names:
        path = root / REPORT_DIR / name
        assert path.read_bytes().startswith(PNG_SIGNATURE)
        image = matplotlib.image.imread(path)
        assert image.shape[0] > 100 and image.shape[1] > 100
        assert f"]({REPORT_DIR}/{name})" in text
    assert "Skipped" not in text
    assert "**Partial sweep**" not in text
    # The failure study's table: PDR of tc-pipe at 1 Mbit/s falls by 10 * fraction.
    study = "Failure study, C1, 30 UAVs at 20 m/s, 1 Mbit/s"
    section = text.split(f"### {study}\n", 1)[1].split("\n### ", 1)[0]
    assert "| tc-pipe | 30 | 87 ± 24.8 (n 3) |" in section


def test_a_figure_without_points_is_skipped_with_its_reason(tmp_path: Path) -> None:
    data = [r for r in rows() if r.scheme != "aodv"]
    for r in data:
        del r.metrics["pdr"]
    root = write_sweep(tmp_path / "sweep", data)
    text = make_report(root).read_text()
    names = set(pngs(root))
    assert not any(n.startswith(("pdr_vs_rate", "failure")) for n in names)
    assert "routing_bars-C1-30uav-20mps-fail0.png" in names
    assert "### PDR, C1, 30 UAVs at 20 m/s\n\n*Skipped: runs.csv has no column 'pdr'*" in text
    assert "*Skipped: the sweep has no target set, UAVs, speed and rate at more than one " in text


def test_a_setting_whose_runs_have_no_value_is_skipped(tmp_path: Path) -> None:
    data = rows()
    other = [
        RunRow("pipe", 2.0, s, {"pdr": None, "coverage": 30.0}, uavs=50, coverage=coverage(s, 0))
        for s in (1, 2)
    ]
    root = write_sweep(tmp_path / "sweep", [*data, *other])
    text = make_report(root).read_text()
    assert (
        "### PDR, C1, 50 UAVs at 20 m/s\n\n*Skipped: no ok run of this setting has a value " in text
    )
    assert "pdr_vs_rate-C1-30uav-20mps-fail0.png" in pngs(root)
    assert "coverage_time-C1-50uav-20mps-fail0.png" in pngs(root)


def test_same_input_gives_the_same_bytes_and_stale_pngs_go(tmp_path: Path) -> None:
    root = write_sweep(tmp_path / "a", [r for r in rows((0.0, 0.2)) if r.rate_mbps == 1.0])
    make_report(root)
    assert len(pngs(root)) == 9  # every kind of figure, the failure study included
    first, first_md = pngs(root), (root / REPORT_MD).read_bytes()
    (root / REPORT_DIR / "pdr_vs_rate-old-setting.png").write_bytes(b"old")
    make_report(root)
    assert pngs(root) == first
    assert (root / REPORT_MD).read_bytes() == first_md


def test_an_unreadable_coverage_csv_drops_only_that_run(tmp_path: Path) -> None:
    data = rows()
    root = write_sweep(tmp_path / "sweep", data)
    bad = data[0]
    (root / "runs" / bad.task_key() / "coverage.csv").write_text("t_s,mean\n0.0,x\n")
    text = make_report(root).read_text()
    left_out = text.split("## Inputs left out\n", 1)[1]
    assert f"runs/{bad.task_key()}/coverage.csv (point {bad.point_id()} seed 1): line 2" in left_out
    cov = table_row(text, "Coverage against time, C1, 30 UAVs at 20 m/s", "tc-pipe")
    assert cov[1] == "5"


def test_points_sharing_scheme_and_rate_are_separate_series(tmp_path: Path) -> None:
    data = [
        RunRow("pipe", 1.0, s, {"pdr": 50.0 + s}, scenario=name, coverage=coverage(s, 0))
        for name in ("c1", "c1-wide")
        for s in (1, 2)
    ]
    root = write_sweep(tmp_path / "sweep", data)
    text = make_report(root).read_text()
    assert table_row(text, "PDR, C1, 30 UAVs at 20 m/s", "pipe (c1-wide)")[1] == "51.5 ± 6.35 (n 2)"
    assert table_row(text, "PDR, C1, 30 UAVs at 20 m/s", "pipe (c1)")[1] == "51.5 ± 6.35 (n 2)"


def test_a_partial_sweep_says_so(tmp_path: Path) -> None:
    data = rows()
    root = write_sweep(tmp_path / "sweep", data, planned={data[0].point_id(): [4, 5]})
    text = make_report(root).read_text()
    assert "- runs: 20 planned (6 points), 18 with a result (ok 18), 2 without" in text
    assert "**Partial sweep**: 2 of 20 runs have no result" in text


# --- refused folders ----------------------------------------------------------------------


def refused(root: Path) -> str:
    with pytest.raises(ReportError) as info:
        make_report(root)
    message = str(info.value)
    assert "\n" not in message
    assert not (root / REPORT_MD).exists()
    return message


def rewrite_runs_csv(root: Path, old: str, new: str, count: int = 1) -> None:
    path = root / "runs.csv"
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, count))


def test_missing_runs_csv(tmp_path: Path) -> None:
    root = write_sweep(tmp_path / "sweep", rows())
    (root / "runs.csv").unlink()
    assert refused(root) == f"{root}/runs.csv: missing (the sweep has written no result yet?)"


def test_missing_manifest_and_missing_folder(tmp_path: Path) -> None:
    root = write_sweep(tmp_path / "sweep", rows())
    (root / "manifest.json").write_text('{"format_version": 1, "sweep": "x"')
    assert refused(root).startswith(f"{root}/manifest.json: not JSON:")
    (root / "manifest.json").unlink()
    assert refused(root) == f"{root}/manifest.json: missing (not a sweep's results folder?)"
    with pytest.raises(ReportError, match="not a folder"):
        make_report(tmp_path / "nowhere")


def test_missing_column(tmp_path: Path) -> None:
    root = write_sweep(tmp_path / "sweep", rows())
    lines = (root / "runs.csv").read_text().splitlines()
    header = lines[0].split(",")
    at = header.index("seed")
    cut = [",".join(c for k, c in enumerate(line.split(",")) if k != at) for line in lines]
    (root / "runs.csv").write_text("\n".join(cut) + "\n")
    assert refused(root) == f"{root}/runs.csv: missing column 'seed' (line 1)"


def test_non_numeric_cell(tmp_path: Path) -> None:
    data = rows()
    root = write_sweep(tmp_path / "sweep", data)
    lines = (root / "runs.csv").read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[3].split(",")
    cells[header.index("pdr")] = "lots"
    lines[3] = ",".join(cells)
    (root / "runs.csv").write_text("\n".join(lines) + "\n")
    assert refused(root) == f"{root}/runs.csv: line 4, column 'pdr': expected a number, got 'lots'"
    rewrite_runs_csv(root, "lots", "1.0")
    rewrite_runs_csv(root, ",30,20.0,", ",thirty,20.0,")
    assert (
        refused(root)
        == f"{root}/runs.csv: line 2, column 'uavs': expected an integer, got 'thirty'"
    )


def test_a_row_whose_key_folder_is_missing(tmp_path: Path) -> None:
    data = rows()
    root = write_sweep(tmp_path / "sweep", data)
    first = sorted(data, key=lambda r: (r.point_id(), r.seed))[1]
    shutil.rmtree(root / "runs" / first.task_key())
    assert refused(root) == (
        f"{root}/runs.csv: line 3, column 'key': no folder runs/{first.task_key()}/ for point "
        f"{first.point_id()!r} seed {first.seed}"
    )


def test_rows_that_contradict_the_manifest_or_each_other(tmp_path: Path) -> None:
    data = rows()
    root = write_sweep(tmp_path / "sweep", data)
    point = sorted(r.point_id() for r in data)[0]
    rewrite_runs_csv(root, f"{point},", "nosuchpoint,")
    assert refused(root) == (
        f"{root}/runs.csv: line 2, column 'point': 'nosuchpoint' is not a point of manifest.json"
    )
    root = write_sweep(tmp_path / "sweep2", data)
    text = (root / "runs.csv").read_text().splitlines()
    (root / "runs.csv").write_text("\n".join([*text, text[1]]) + "\n")
    message = refused(root)
    assert message.startswith(f"{root}/runs.csv: line {len(text) + 1}: point ")
    assert message.endswith("seed 1 already on line 2")


def test_the_cli_refuses_in_one_line_and_reports_the_path(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = write_sweep(tmp_path / "sweep", rows())
    (root / "runs.csv").unlink()
    assert main(["report", str(root)]) == 2
    err = capsys.readouterr().err
    assert err == f"gcs: error: {root}/runs.csv: missing (the sweep has written no result yet?)\n"
    write_sweep(root, rows())
    assert main(["report", str(root)]) == 0
    assert capsys.readouterr().out == f"report: {root / REPORT_MD}\n"
    assert load_sweep(root).manifest.total_tasks == 18
