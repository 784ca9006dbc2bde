"""gspknn.io: the pandas-free record writer gives what the DataFrame writer gives."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from gspknn.io import read_parquet, write_parquet, write_records
from tests.conftest import REPO

ROWS = [
    {"terrain_id": "t0", "status": "ok", "v_max": 6.38, "steps": 4521, "locked": False,
     "reason": "steady state", "sinkage": math.nan, "note": None},
    {"terrain_id": "t1é", "status": "failed", "v_max": np.float64(0.5), "steps": np.int64(7),
     "locked": np.bool_(True), "reason": "", "sinkage": -0.0, "note": None},
]  # fmt: skip


@pytest.mark.parametrize("rows", [ROWS[:1], ROWS])
def test_records_read_back_as_the_dataframe_writer_writes(tmp_path, rows) -> None:
    write_records(rows, tmp_path / "a.parquet", source="test")
    write_parquet(pd.DataFrame(rows), tmp_path / "b.parquet")
    a, b = read_parquet(tmp_path / "a.parquet"), read_parquet(tmp_path / "b.parquet")
    pd.testing.assert_frame_equal(a, b)
    schema_a, schema_b = (pq.read_schema(tmp_path / f) for f in ("a.parquet", "b.parquet"))
    assert schema_a.types == schema_b.types
    assert schema_a.metadata == {b"source": b"test"}
    assert a.loc[0, "v_max"] == rows[0]["v_max"] and math.isnan(a.loc[0, "sinkage"])


def test_nulls_in_typed_columns(tmp_path) -> None:
    rows = [{"x": 1.5, "s": None, "i": 3}, {"x": None, "s": "b", "i": None}]
    write_records(rows, tmp_path / "n.parquet")
    t = pq.read_table(tmp_path / "n.parquet")
    assert t.to_pylist() == rows
    assert [str(ty) for ty in t.schema.types] == ["double", "large_string", "int64"]


def test_bad_rows_are_refused(tmp_path) -> None:
    with pytest.raises(ValueError, match="same keys"):
        write_records([{"a": 1}, {"b": 1}], tmp_path / "x.parquet")
    with pytest.raises(TypeError, match="not scalars"):
        write_records([{"a": [1, 2]}], tmp_path / "x.parquet")
    with pytest.raises(TypeError, match="not scalars"):
        write_records([{"a": 1}, {"a": "1"}], tmp_path / "x.parquet")
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_record_writer_does_not_import_pandas(tmp_path) -> None:
    code = (
        "import sys\n"
        "from gspknn.io import write_records\n"
        f"write_records([{{'a': 1.0, 'b': 'x', 'c': True, 'd': 2}}], {str(tmp_path / 'r.parquet')!r})\n"  # noqa: E501
        "print('pandas' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "False", out.stdout + out.stderr
