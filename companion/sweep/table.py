"""The sweep's columnar files: Parquet when pyarrow is installed (the `sweep` extra), else CSV.

Files are written to a temporary name and renamed, so that an interrupted sweep never leaves a
half-written chunk that a resumed one would take for done.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

Row = dict[str, Any]


def have_parquet() -> bool:
    try:
        import pyarrow  # noqa: F401, PLC0415 - optional
    except ImportError:
        return False
    return True


def suffix(fmt: str) -> str:
    if fmt not in ("parquet", "csv"):
        raise ValueError(f"table format must be parquet or csv, got {fmt!r}")
    if fmt == "parquet" and not have_parquet():
        raise ValueError("Parquet needs pyarrow: pip install 'companion[sweep]', or use csv")
    return "." + fmt


def write_rows(rows: Sequence[Row], columns: Sequence[str], types: dict[str, type],
               path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    if path.suffix == ".parquet":
        import pyarrow as pa  # noqa: PLC0415 - optional
        import pyarrow.parquet as pq  # noqa: PLC0415

        arrow = {str: pa.string(), int: pa.int64(), float: pa.float64(), bool: pa.bool_()}
        schema = pa.schema([(c, arrow[types[c]]) for c in columns])
        table = pa.table({c: [r[c] for r in rows] for c in columns}, schema=schema)
        pq.write_table(table, tmp)
    else:
        with tmp.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(columns)
            w.writerows([[_text(r[c]) for c in columns] for r in rows])
    os.replace(tmp, path)


def _text(v: Any) -> str:
    return repr(v) if isinstance(v, float) else str(v)  # repr: floats read back exactly


def read_rows(path: Path, types: dict[str, type]) -> list[Row]:
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq  # noqa: PLC0415 - optional

        rows: list[Row] = pq.read_table(path).to_pylist()
        return rows
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        out = []
        for r in reader:  # a short or long line (a file cut off, a bad edit) is refused
            if None in r or None in r.values():
                raise ValueError(f"{path}: line {reader.line_num}: not "
                                 f"{len(reader.fieldnames or [])} fields")
            out.append({k: _parse(types[k], v) for k, v in r.items()})
        return out


def _parse(kind: type, text: str) -> Any:
    if kind is bool:
        return text == "True"
    if kind is float:
        return float(text) if text else math.nan
    return kind(text)
