"""The tidy table: one row per run, controller and robot (ids, parameters, status, metrics),
as CSV (floats in full precision) and Parquet; :func:`write_outputs` writes every output.
"""

from __future__ import annotations

import csv
import io
import sys
from pathlib import Path
from typing import Any

from flatsim.io import write_atomic, write_text
from flatsim.schema import is_number
from flatsim.sweep.figures import study_figure
from flatsim.sweep.spec import ID_COLUMNS, METRICS, ROW_COLUMNS, Sweep
from flatsim.sweep.summary import render_summary


def parameter_names(sweep: Sweep) -> list[str]:
    """Parameter columns: every study's varied names, in order of first appearance."""
    names: list[str] = []
    for study in sweep.studies:
        names.extend(v.name for v in study.vary if v.name not in names)
    return names


def columns(sweep: Sweep) -> list[str]:
    """Column order of the tidy table."""
    return [*ID_COLUMNS, *parameter_names(sweep), *ROW_COLUMNS, *METRICS]


def table_rows(sweep: Sweep, raw: list[dict]) -> list[dict]:
    """Stored chunk rows -> tidy rows in :func:`columns` order (parameters spread out)."""
    cols = columns(sweep)
    out = []
    for r in raw:
        row = {"sweep": sweep.name, **{k: v for k, v in r.items() if k != "point"}}
        row.update({name: r["point"].get(name) for name in parameter_names(sweep)})
        out.append({c: row.get(c) for c in cols})
    return out


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def to_csv(rows: list[dict], cols: list[str]) -> str:
    """CSV text: floats in full precision (``repr``), missing values empty."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for row in rows:
        w.writerow([_cell(row[c]) for c in cols])
    return buf.getvalue()


def read_csv(path: Path) -> list[dict]:
    """The table back from ``results.csv`` (numbers as float, empty as None)."""
    def value(text: str) -> Any:
        if text == "":
            return None
        try:
            return float(text)
        except ValueError:
            return text

    with open(path, newline="") as fh:
        return [{k: value(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def write_parquet(rows: list[dict], cols: list[str], path: Path) -> bool:
    """Write the table as Parquet with pyarrow; False (nothing written) without pyarrow."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    arrays = {}
    for c in cols:
        values = [row[c] for row in rows]
        present = [v for v in values if v is not None]
        if c in ("run", "repeat", "seed"):
            arrays[c] = pa.array(values, type=pa.int64())
        elif present and all(is_number(v) for v in present):
            arrays[c] = pa.array([None if v is None else float(v) for v in values], type=pa.float64())
        else:
            arrays[c] = pa.array([None if v is None else str(v) for v in values], type=pa.string())
    table = pa.table(arrays)
    write_atomic(path, lambda p: pq.write_table(table, p))
    return True


def write_outputs(sweep: Sweep, rows: list[dict], out: Path) -> list[str]:
    """``results.csv``, ``results.parquet``, ``figures/*.png``, ``SUMMARY.md``; returns the names."""
    cols = columns(sweep)
    written = ["results.csv"]
    write_text(out / "results.csv", to_csv(rows, cols))
    if write_parquet(rows, cols, out / "results.parquet"):
        written.append("results.parquet")
    else:
        print("note: results.parquet not written: pyarrow is not installed "
              "(pip install pyarrow, or pip install -e '.[parquet]' from a clone)",
              file=sys.stderr)
    figures = {}
    for study in sweep.studies:
        name = f"figures/{study.name}.png"
        if study_figure(sweep, study, rows, out / name):
            figures[study.name] = name
            written.append(name)
    write_text(out / "SUMMARY.md", render_summary(sweep, rows, figures))
    written.append("SUMMARY.md")
    return written
