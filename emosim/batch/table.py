"""The batch's table: one row per item, as results.parquet (pyarrow), results.csv and results.md.

Columns: `item` (the input), `status` (ok / failed), `error`, `seconds`, then the item's
results in the order they first appear. A column pyarrow cannot type (mixed kinds of
value) goes to parquet as JSON text.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any, Sequence

from emosim.io import atomic_path, atomic_write_text

__all__ = ["LEAD_COLUMNS", "table_columns", "write_table", "read_parquet_rows", "markdown_table", "has_pyarrow"]

#: The first columns of every table.
LEAD_COLUMNS: tuple[str, ...] = ("item", "status", "error", "seconds")


def has_pyarrow() -> bool:
    """Whether results.parquet can be written (`pip install 'emosim[batch]'`)."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return False
    return True


def table_columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """LEAD_COLUMNS (those some row has), then every other key in the order it first appears."""
    columns = [c for c in LEAD_COLUMNS if any(c in row for row in rows)]
    seen = set(columns)
    for row in rows:
        for key in row:
            if key not in seen:
                seen.add(key)
                columns.append(key)
    return columns


def _cell(value: Any) -> Any:
    """A scalar for the table: lists and dicts as JSON text, NaN and infinities as missing."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return value


def _fmt(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def markdown_table(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> str:
    """A markdown table of `rows` with `columns` (pipes in cells escaped)."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        lines.append("| " + " | ".join(_fmt(_cell(row.get(c))).replace("|", "\\|").replace("\n", " ")
                                       for c in columns) + " |")
    return "\n".join(lines) + "\n"


def _write_parquet(rows: list[dict[str, Any]], columns: list[str], path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = {}
    for c in columns:
        values = [_cell(r.get(c)) for r in rows]
        try:
            arrays[c] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # e.g. a bool in one row, a string in another
            arrays[c] = pa.array([None if v is None else json.dumps(v) for v in values], type=pa.string())
    with atomic_path(path, suffix=".parquet") as tmp:
        pq.write_table(pa.table(arrays), tmp)


def write_table(rows: Sequence[dict[str, Any]], folder: str | os.PathLike, stem: str = "results",
                markdown_columns: Sequence[str] | None = None) -> list[Path]:
    """Write `rows` as STEM.parquet (if pyarrow is installed), STEM.csv and STEM.md in `folder`, atomically.

    Args:
        rows: one dict per row.
        folder: output folder.
        stem: file name without suffix.
        markdown_columns: the columns of the markdown table (default all; those absent are dropped).
    Returns:
        The paths written.
    """
    folder = Path(folder)
    rows = list(rows)
    columns = table_columns(rows)
    written = []
    if has_pyarrow():
        _write_parquet(rows, columns, folder / f"{stem}.parquet")
        written.append(folder / f"{stem}.parquet")
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow(["" if _cell(row.get(c)) is None else _cell(row.get(c)) for c in columns])
    atomic_write_text(folder / f"{stem}.csv", buffer.getvalue())
    written.append(folder / f"{stem}.csv")
    md_columns = [c for c in (markdown_columns or columns) if c in columns]
    atomic_write_text(folder / f"{stem}.md", markdown_table(rows, md_columns))
    written.append(folder / f"{stem}.md")
    return written


def read_parquet_rows(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The rows of a table written by `write_table` (needs pyarrow)."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()
