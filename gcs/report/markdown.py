"""report.md: the sweep's header, then each figure (or why it was skipped) with its tables."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from gcs.report.aggregate import Cell

__all__ = ["Entry", "Part", "Table", "fmt_cell", "render"]


@dataclass(frozen=True, slots=True)
class Table:
    """A Markdown table: the numbers behind a figure."""

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True, slots=True)
class Entry:
    """One figure: its PNG (a path relative to report.md) or, if skipped, the reason."""

    title: str
    png: str | None = None
    skipped: str | None = None
    tables: tuple[Table, ...] = ()


@dataclass(slots=True)
class Part:
    """A section of the report: one kind of figure, over the settings."""

    heading: str
    intro: str
    entries: list[Entry] = field(default_factory=list)


def fmt_cell(cell: Cell) -> str:
    """``mean ± ci95 (n N)``; no ± with one value, ``–`` with none."""
    if cell.n == 0 or not math.isfinite(cell.mean):
        return "–"
    if cell.n == 1 or not math.isfinite(cell.ci95):
        return f"{cell.mean:.4g} (n {cell.n})"
    # The CI to the mean's last shown digit: a CI of float noise (1e-15) reads "0".
    digits = 3 - math.floor(math.log10(abs(cell.mean))) if cell.mean else 4
    return f"{cell.mean:.4g} ± {round(cell.ci95, max(0, digits)):.3g} (n {cell.n})"


def _escape(text: str) -> str:
    return text.replace("|", "\\|")


def _table(table: Table) -> list[str]:
    lines = [
        "| " + " | ".join(_escape(h) for h in table.header) + " |",
        "|" + "|".join("---" for _ in table.header) + "|",
    ]
    lines += ["| " + " | ".join(_escape(c) for c in row) + " |" for row in table.rows]
    return lines


def render(header: Sequence[str], parts: Sequence[Part], dropped: Sequence[str]) -> str:
    """The whole report.md text (``header``: its opening lines, Markdown)."""
    lines = [*header, ""]
    for part in parts:
        lines += [f"## {part.heading}", "", part.intro, ""]
        for entry in part.entries:
            lines += [f"### {entry.title}", ""]
            if entry.skipped is not None:
                lines += [f"*Skipped: {entry.skipped}*", ""]
                continue
            if entry.png is not None:
                lines += [f"![{_escape(entry.title)}]({entry.png})", ""]
            for table in entry.tables:
                lines += [*_table(table), ""]
    if dropped:
        lines += ["## Inputs left out", ""]
        lines += [f"- {d}" for d in dropped]
        lines.append("")
    return "\n".join(lines)
