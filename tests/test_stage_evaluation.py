"""The evaluation CLI: experiments and tables from dataset files, bad datasets refused."""

from __future__ import annotations

import json

import pandas as pd

from gspknn.cli import EXIT_BAD_INPUT, main
from tests.test_experiments import TINY_BPNN, TINY_PKNN, synthetic_design, synthetic_sequence

PARAMS = json.dumps(
    {
        "evaluation": {"repeats": 2, "cv_folds": 3, "fig6_models": ["pknn", "bpnn", "knn"]},
        "models": {"pknn": TINY_PKNN, "bpnn": TINY_BPNN},
    }
)


def _write(tmp_path, name: str, n: int, method: str) -> str:
    path = tmp_path / f"{name}.parquet"
    # one run failed (v_kmh NaN): left out of the fits, and it must not break the dataset id
    synthetic_design(name, synthetic_sequence(method, n, 1), n, failed=(1,)).to_parquet(path)
    return f"{name}={path}"


def test_fig6_and_table2_from_files(tmp_path) -> None:
    ds = _write(tmp_path, "gs_30", 30, "gaussian")
    runs = tmp_path / "runs.parquet"
    args = [
        "experiment",
        "--kind",
        "fig6",
        "--dataset",
        ds,
        "--params",
        PARAMS,
        "--seed",
        "3",
        "--out",
        str(runs),
    ]
    assert main(args) == 0
    r = pd.read_parquet(runs)
    # one row per model x repeat x class count
    assert len(r) == 3 * 2 * 3 and set(r["model"]) == {"pknn", "bpnn", "knn"}
    csv, md = tmp_path / "t2.csv", tmp_path / "t2.md"
    assert (
        main(
            [
                "table",
                "--kind",
                "II",
                "--input",
                str(runs),
                "--params",
                PARAMS,
                "--seed",
                "3",
                "--csv",
                str(csv),
                "--md",
                str(md),
            ]
        )
        == 0
    )
    t2 = pd.read_csv(csv)
    assert t2["row"].tolist() == ["BPNN", "PKNN"]
    assert {"R", "R_paper", "MAPE_pct_paper"} <= set(t2.columns)
    assert t2.loc[t2["row"] == "PKNN", "R_paper"].item() == 0.97


def test_table5_needs_validation_sets_and_datasets_are_checked(tmp_path, capsys) -> None:
    gs = _write(tmp_path, "gs_30", 30, "gaussian")
    val = _write(tmp_path, "val_10", 10, "random")
    out = tmp_path / "t5.parquet"
    args = [
        "experiment",
        "--kind",
        "table5",
        "--dataset",
        gs,
        "--dataset",
        val,
        "--params",
        PARAMS,
        "--seed",
        "3",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    t5 = pd.read_parquet(out)
    assert set(t5["test_design"]) == {"val_10"} and t5["n_test"].eq(9).all()
    not_a_dataset = tmp_path / "rasters.parquet"
    pd.DataFrame({"id": [1], "c_kpa": [5.0]}).to_parquet(not_a_dataset)
    args = [
        "experiment",
        "--kind",
        "table3",
        "--dataset",
        f"gs_30={not_a_dataset}",
        "--params",
        PARAMS,
        "--seed",
        "3",
        "--out",
        str(tmp_path / "t3.parquet"),
    ]
    assert main(args) == EXIT_BAD_INPUT
    assert "not a co-simulation dataset" in capsys.readouterr().err
    assert not (tmp_path / "t3.parquet").exists()


def test_plot_job_loads_no_model_library(tmp_path) -> None:
    """A job that only draws from results (here Fig. 5 from a dataset) never loads torch,
    scikit-learn or scipy.stats: their imports cost a figure, table or report job 2-5 s."""
    import subprocess
    import sys

    path = tmp_path / "gs_30.parquet"
    synthetic_design("gs_30", synthetic_sequence("gaussian", 30, 1), 30).to_parquet(path)
    out_png = tmp_path / "fig5.png"
    code = (
        "import sys\n"
        "from gspknn.cli import main\n"
        f"rc = main(['plot', '--figure', 'fig5', '--input', {str(path)!r},"
        f" '--params', {PARAMS!r}, '--seed', '1', '--out', {str(out_png)!r}])\n"
        "loaded = {m.split('.')[0] for m in sys.modules} & {'torch', 'sklearn', 'mlflow'}\n"
        "print(rc, sorted(loaded), 'scipy.stats' in sys.modules)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split("\n")[-2] == "0 [] False", res.stdout + res.stderr
    assert out_png.read_bytes()[:4] == b"\x89PNG"
