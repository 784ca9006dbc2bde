"""Thin I/O at the edges: atomic Parquet, CSV, JSON and PNG writes.

Every writer goes through :func:`atomic_path`: the file is written under a temporary name in the
destination folder and renamed into place only when complete, so a killed job never leaves a
half-written output behind (``os.replace`` is atomic on POSIX within one file system).
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pyarrow.parquet as pq

if TYPE_CHECKING:  # imported where used (frame_id): a co-simulation job never loads pandas
    import pandas as pd


class InputError(ValueError):
    """A bad input file or value; the message names the file or field and what is wrong."""


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` on success, delete on error."""
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o644)
        os.replace(tmp_path, final)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def write_parquet(df: pd.DataFrame, path: str | os.PathLike[str], **metadata: str) -> None:
    """Write ``df`` (index dropped) to Parquet atomically; ``metadata`` goes into the schema.

    The bytes depend only on the data, the metadata and the library versions, so the same
    inputs give byte-identical files (the determinism tests rely on it).
    """
    _write_table(pa.Table.from_pandas(df, preserve_index=False), path, metadata)


def _write_table(table: pa.Table, path: str | os.PathLike[str], metadata: dict[str, str]) -> None:
    """``table`` with ``metadata`` added to its schema's, written to Parquet atomically."""
    if metadata:
        meta = dict(table.schema.metadata or {})
        meta.update({k.encode(): v.encode() for k, v in metadata.items()})
        table = table.replace_schema_metadata(meta)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


def _record_column(values: list[Any]) -> pa.Array:
    """One column of Python scalars (bool, int, float, str or None) as an Arrow array, built
    from its buffers: pyarrow's converters from Python objects (``pa.array``,
    ``Table.from_pylist``) import pandas on first use, 0.3-0.5 s in a fresh process."""
    import numpy as np

    values = [v.item() if isinstance(v, np.generic) else v for v in values]
    present = [v is not None for v in values]
    kinds = {type(v) for v in values if v is not None}
    n = len(values)
    if not kinds:
        return pa.Array.from_buffers(pa.null(), n, [None], null_count=n)
    validity = None if all(present) else pa.py_buffer(np.packbits(present, bitorder="little"))
    nulls = present.count(False)
    if kinds == {bool}:
        bits = np.packbits([bool(v) for v in values], bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), n, [validity, pa.py_buffer(bits)], nulls)
    if kinds == {int}:
        data = np.array([v if v is not None else 0 for v in values], dtype=np.int64)
        return pa.Array.from_buffers(pa.int64(), n, [validity, pa.py_buffer(data)], nulls)
    if kinds <= {int, float}:
        data = np.array([v if v is not None else 0.0 for v in values], dtype=np.float64)
        return pa.Array.from_buffers(pa.float64(), n, [validity, pa.py_buffer(data)], nulls)
    if kinds == {str}:
        encoded = [v.encode() if v is not None else b"" for v in values]
        offsets = np.concatenate([[0], np.cumsum([len(b) for b in encoded])]).astype(np.int64)
        buffers = [validity, pa.py_buffer(offsets), pa.py_buffer(b"".join(encoded))]
        return pa.Array.from_buffers(pa.large_string(), n, buffers, nulls)
    raise TypeError(f"a record column holds {sorted(k.__name__ for k in kinds)}: not scalars")


def write_records(
    rows: list[dict[str, Any]], path: str | os.PathLike[str], **metadata: str
) -> None:
    """Write ``rows`` (dicts of the same keys, each value a bool, int, float, str or None) to
    Parquet atomically, without pandas: what :func:`write_parquet` writes for a DataFrame of
    them (strings as large_string, as pandas 3's str columns), read back by
    :func:`read_parquet` to the same frame. A co-simulation job writes its one record this way
    and so never imports pandas (tests/test_io.py)."""
    names = list(rows[0]) if rows else []
    if any(list(r) != names for r in rows):
        raise ValueError("write_records: every row needs the same keys in the same order")
    columns = [_record_column([r[k] for r in rows]) for k in names]
    _write_table(pa.Table.from_arrays(columns, names=names), path, metadata)


def read_parquet(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Read a Parquet file, turning a missing or corrupt file into an :class:`InputError`."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: file not found")
    try:
        return pq.read_table(p).to_pandas()
    except (pa.ArrowException, OSError) as exc:
        raise InputError(f"{p}: not a readable Parquet file ({exc})") from exc


def parquet_metadata(path: str | os.PathLike[str]) -> dict[str, str]:
    """The key-value metadata stored by :func:`write_parquet` (pandas' own entry left out)."""
    meta = pq.read_schema(path).metadata or {}
    return {k.decode(): v.decode() for k, v in meta.items() if k != b"pandas"}


def frame_id(df: pd.DataFrame, length: int = 16) -> str:
    """A content id of a table's values (NaN allowed), independent of its index."""
    import hashlib

    import pandas as pd

    digest = pd.util.hash_pandas_object(df, index=False).to_numpy().tobytes()
    cols = ",".join(map(str, df.columns)).encode()
    return hashlib.sha256(cols + digest).hexdigest()[:length]


def write_json(obj: Any, path: str | os.PathLike[str]) -> None:
    """Write ``obj`` as sorted, indented JSON atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")


def write_text(text: str, path: str | os.PathLike[str]) -> None:
    """Write a text file atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def save_figure(fig: Any, path: str | os.PathLike[str], **kwargs: Any) -> None:
    """Save a matplotlib figure atomically (format taken from the final name's suffix)."""
    final = Path(path)
    kwargs.setdefault("format", final.suffix.lstrip(".") or "png")
    kwargs.setdefault("metadata", {"Software": None})
    with atomic_path(final) as tmp:
        fig.savefig(tmp, **kwargs)
