"""The soil table: per soil ID, the mean and standard deviation of c and phi (paper Table I)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from gspknn.io import InputError

SOIL_COLUMNS = ("soil_id", "c_mean_kpa", "c_std_kpa", "phi_mean_deg", "phi_std_deg")


def read_soil_table(path: str | Path) -> pd.DataFrame:
    """Read and check a soil table CSV; the error names the file, row and column at fault."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"soil table {p}: file not found")
    try:
        df = pd.read_csv(p)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"soil table {p}: not a readable CSV ({exc})") from exc
    missing = [c for c in SOIL_COLUMNS if c not in df.columns]
    if missing:
        raise InputError(f"soil table {p}: missing column(s) {missing}; need {list(SOIL_COLUMNS)}")
    df = df[list(SOIL_COLUMNS)]
    if df.empty:
        raise InputError(f"soil table {p}: no rows")
    for col in SOIL_COLUMNS:
        values = pd.to_numeric(df[col], errors="coerce")
        bad = values.isna() | ~np.isfinite(values)
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0]) + 2  # +1 header, +1 one-based
            raise InputError(f"soil table {p}, line {row}: column {col} is not a finite number")
        df[col] = values
    if np.any(df["soil_id"] != np.round(df["soil_id"])):
        raise InputError(f"soil table {p}: soil_id must be an integer")
    df["soil_id"] = df["soil_id"].astype(np.int64)
    if df["soil_id"].duplicated().any():
        dup = sorted(set(df.loc[df["soil_id"].duplicated(), "soil_id"]))
        raise InputError(f"soil table {p}: duplicate soil_id {dup}")
    checks = [
        ("c_std_kpa", df["c_std_kpa"] > 0, "must be > 0"),
        ("phi_std_deg", df["phi_std_deg"] > 0, "must be > 0"),
        ("c_mean_kpa", df["c_mean_kpa"] >= 0, "must be >= 0"),
        (
            "phi_mean_deg",
            (df["phi_mean_deg"] > 0) & (df["phi_mean_deg"] < 90),
            "must be in (0, 90)",
        ),
    ]
    for col, ok, what in checks:
        if not ok.all():
            i = int(np.flatnonzero(~ok.to_numpy())[0])
            raise InputError(
                f"soil table {p}: {col} {what}, got {df[col].iloc[i]} for soil_id "
                f"{df['soil_id'].iloc[i]}"
            )
    return df.sort_values("soil_id").reset_index(drop=True)
