"""Tables II-V with the paper's numbers, the figures of section V, and the report."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from affine import Affine

from gspknn.evaluation import figures, report, tables
from gspknn.evaluation.experiments import speed_class_edges, time_accounting
from gspknn.terrain.raster import GridGeometry
from tests.test_experiments import synthetic_design, synthetic_sequence

REFERENCE = Path(__file__).resolve().parents[2] / "shared" / "reference"


def _metric_rows(labels: list[str], **extra) -> pd.DataFrame:
    n = len(labels)
    base = {
        "row": labels,
        "R": np.linspace(0.9, 0.95, n),
        "R_std": 0.01,
        "MAPE_pct": np.linspace(5.0, 4.0, n),
        "MAPE_pct_std": 0.5,
        "MSE": np.linspace(6.0, 3.0, n),
        "MSE_std": 0.2,
        "P": np.linspace(0.9, 0.96, n),
        "P_std": 0.02,
        "n_splits": 10,
        "n_test": 198.0,
        "mape_excluded_pct": 1.5,
        "P_classes": 7,
        "n_excluded": 2,
    }
    return pd.DataFrame({**base, **extra})


def _table5_rows() -> pd.DataFrame:
    rows = []
    for model in ("BPNN", "PKNN"):
        for vd, n in (("val_20", 20), ("val_200", 200)):
            for k, wrong in zip((2, 5, 7), (0, 1, 3), strict=True):
                rows.append(
                    {
                        "row": model,
                        "model": model.lower(),
                        "classes": k,
                        "test_design": vd,
                        "n_test": n,
                        "n_excluded": 0,
                        "incorrect": wrong * (n // 20),
                        "error_pct": 100 * wrong / 20,
                        "ci_low_pct": 1.0,
                        "ci_high_pct": 30.0,
                        "confidence": 0.95,
                    }
                )
    return pd.DataFrame(rows)


def _fig6_summary() -> pd.DataFrame:
    rows = []
    for size in (220, 440, 660):
        for i, m in enumerate(("pknn", "bpnn", "boosted_trees", "knn", "svm")):
            for k in (2, 5, 7):
                acc = 0.99 - 0.02 * k - 0.01 * i + 0.02 * size / 660
                rows.append(
                    {
                        "design": f"gs_{size}",
                        "method": "gaussian",
                        "size": size,
                        "model": m,
                        "n_classes": k,
                        "accuracy_mean": acc,
                        "accuracy_std": 0.02,
                        "repeats": 10,
                    }
                )
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------------------------
@pytest.mark.skipif(not REFERENCE.is_dir(), reason="shared reference folder not present")
def test_paper_copies_match_the_reference():
    for name in ("paper_tables.csv", "paper_table5.csv"):
        ours = (Path(tables.__file__).parent / "data" / name).read_bytes()
        assert ours == (REFERENCE / name).read_bytes(), name


def test_paper_numbers_beside_ours():
    t2 = tables.comparison("II", _metric_rows(["BPNN", "PKNN"]))
    assert t2["R_paper"].tolist() == [0.89, 0.97]
    assert t2["MAPE_pct_paper"].tolist() == [8.96, 3.45]
    assert t2["P_paper"].tolist() == [0.94, 0.98]
    t3 = tables.comparison("III", _metric_rows(["{CI,theta}", "{c,phi,theta}"]))
    assert t3["MSE_paper"].tolist() == [4.66, 3.01]
    labels = ["Random sampling", "LHS", "Gaussian sampling"] * 2
    ev = ["cv"] * 3 + ["holdout"] * 3
    t4 = tables.comparison(
        "IV", _metric_rows(labels, evaluation=ev, test_design=["x"] * 3 + ["val_200"] * 3)
    )
    assert t4["R_paper"].iloc[:3].tolist() == [0.82, 0.89, 0.97]
    assert t4["R_paper"].iloc[3:].isna().all()  # held-out rows have no paper counterpart
    t5 = tables.comparison("V", _table5_rows()).set_index(["row", "test_design", "classes"])
    assert t5.loc[("BPNN", "val_20", 7), "incorrect_paper"] == 3
    assert t5.loc[("PKNN", "val_20", 7), "error_pct_paper"] == 5
    assert t5.xs("val_200", level="test_design")["incorrect_paper"].isna().all()
    with pytest.raises(ValueError, match="kind"):
        tables.comparison("VI", t2)


def test_write_table_csv_and_markdown(tmp_path):
    ours = _metric_rows(["BPNN", "PKNN"])
    comp = tables.write_table("II", ours, tmp_path / "t2.csv", tmp_path / "t2.md")
    back = pd.read_csv(tmp_path / "t2.csv")
    assert back["row"].tolist() == ["BPNN", "PKNN"]
    np.testing.assert_allclose(back["R"], comp["R"], rtol=1e-5)
    np.testing.assert_allclose(back["R_paper"], [0.89, 0.97])
    md = (tmp_path / "t2.md").read_text()
    assert "| Row | R | paper R |" in md
    assert "0.950 ± 0.010" in md and "| 0.970 |" in md
    assert "1.5-1.5 % of the test terrains" in md  # what MAPE left out
    assert "up to 2 per table row" in md  # failed runs
    assert "paper_tables.csv" in md
    md5 = tables.markdown("V", tables.comparison("V", _table5_rows()))
    assert "| PKNN | 7 | val_20 | 20 | 3 | 15.0 | 1.0-30.0 | 1 | 5 |" in md5
    fig6 = tables.markdown("fig6", _fig6_summary())
    assert "7 classes, n = 660" in fig6 and fig6.count("\n| ") == 5 + 1  # header + 5 models


# --------------------------------------------------------------------------------------------
def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=40)
    return buf.getvalue()


def test_figures_render():
    seq = synthetic_sequence("gaussian", 200, 1)
    f5 = figures.fig5(synthetic_design("gs_200", seq, 200, failed=(4,)))
    assert len(f5.axes) == 3 and _png(f5).startswith(b"\x89PNG")
    # the bars of each panel hold every usable run exactly once
    for ax in f5.axes:
        assert sum(p.get_height() for p in ax.patches) == 199
    f6 = figures.fig6(_fig6_summary())
    assert len(f6.axes) == 3 and _png(f6).startswith(b"\x89PNG")
    assert [len(ax.get_lines()) for ax in f6.axes] == [5, 5, 5]
    with pytest.raises(ValueError, match="several methods"):
        figures.fig6(pd.concat([_fig6_summary(), _fig6_summary().assign(method="lhs")]))


def test_fig7_map_north_up_with_nodata():
    rows, cols = 4, 5
    edges = speed_class_edges((0, 70), (7,))[7]
    r, c = np.nonzero(np.ones((rows, cols), bool))
    keep = ~((r == 0) & (c == 0))
    pred = pd.DataFrame(
        {"row": r[keep], "col": c[keep], "v_pred_kmh": 10.0 * r[keep] + 1.0}
    ).assign(speed_class=lambda d: (d["v_pred_kmh"] // 10).astype(int))
    north_up = GridGeometry(rows, cols, Affine(10.0, 0, 0.0, 0, -10.0, 40.0), "EPSG:32649")
    fig = figures.fig7(pred, north_up, edges=edges)
    assert len(fig.axes) == 2  # the map and its colour bar
    img = fig.axes[0].images[0].get_array()
    assert img.mask[0, 0]  # the missing raster is nodata
    np.testing.assert_array_equal(img[1:, 0], [1, 2, 3])  # row 0 (north) drawn at the top
    # a south-up grid (row 0 at the southern edge) is flipped so north stays up
    south_up = GridGeometry(rows, cols, Affine(10.0, 0, 0.0, 0, 10.0, 0.0), "EPSG:32649")
    img = figures.fig7(pred, south_up, edges=edges).axes[0].images[0].get_array()
    np.testing.assert_array_equal(img[:, 1], [3, 2, 1, 0])
    assert img.mask[-1, 0]
    assert _png(fig).startswith(b"\x89PNG")


# --------------------------------------------------------------------------------------------
def test_report_puts_our_numbers_beside_the_papers():
    comps = {
        "II": tables.comparison("II", _metric_rows(["BPNN", "PKNN"])),
        "V": tables.comparison("V", _table5_rows()),
        "fig6": _fig6_summary(),
    }
    t = time_accounting(pd.Series(np.full(660, 1800.0)), 5490, surrogate_seconds=30.0)
    text = report.build_report(
        comparisons=comps,
        settings={"speed_range_kmh": [0, 110], "class_counts": [2, 5, 7], "p_classes": 7},
        time=t,
        map_seconds=0.0123,
        n_map_rasters=5490,
        figures={"fig7": "figures/fig7.png"},
    )
    assert "## Table II" in text and "| BPNN | 0.900 ± 0.010 | 0.890 |" in text
    assert "R +0.050 (paper +0.080)" in text  # PKNN minus BPNN, ours and the paper's
    assert "(not computed in this run)" in text  # Tables III and IV were not given
    assert "| campaign / full traversal | 12.0 % | 12 % |" in text
    assert "| campaign simulation time | 330.00 h |" in text
    assert "0.012 s" in text and "5490 rasters" in text
    assert "![Fig. 7: predicted mobility map](figures/fig7.png)" in text
    assert "PKNN, 7 classes, 660 terrains: 87.0 %" in text
    assert "for 15 of 15 model x design-size cases" in text
    # the numbers follow the inputs (nothing is hard-coded)
    t2 = time_accounting(pd.Series(np.full(330, 1800.0)), 5490)
    other = report.build_report(comparisons=comps, settings={}, time=t2)
    assert "| campaign / full traversal | 6.0 % | 12 % |" in other
