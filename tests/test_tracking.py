"""MLflow tracking on a SQLite store: params, metrics, dataset id, git commit, failure status."""

from __future__ import annotations

import pytest

from gspknn.tracking import _flatten, tracked_run


def test_disabled_tracking_is_a_no_op(tmp_path) -> None:
    cfg = {"enabled": False, "uri": f"sqlite:///{tmp_path}/m.db", "experiment": "x"}
    with tracked_run(cfg, "r", params={"a": 1}) as run:
        run.log_metrics({"m": 1.0})
        assert not run.active
    assert not (tmp_path / "m.db").exists()


def test_flatten_nested_params() -> None:
    assert _flatten({"pso": {"n": 40, "s": 0.729}, "seed": 1}) == {
        "pso.n": "40",
        "pso.s": "0.729",
        "seed": "1",
    }


def test_run_is_recorded_in_sqlite(tmp_path) -> None:
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path}/mlflow.db"
    cfg = {"enabled": True, "uri": uri, "experiment": "test"}
    art = tmp_path / "table.csv"
    art.write_text("a,b\n1,2\n")
    with tracked_run(cfg, "fit", params={"pso": {"n": 40}}, dataset_id="abc123") as run:
        run.log_metrics({"R": 0.97})
        run.log_artifact(art)
    with pytest.raises(RuntimeError), tracked_run(cfg, "broken") as run:
        raise RuntimeError("boom")
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name("test")
    runs = {r.info.run_name: r for r in client.search_runs([exp.experiment_id])}
    ok = runs["fit"]
    assert ok.info.status == "FINISHED" and runs["broken"].info.status == "FAILED"
    assert ok.data.params["pso.n"] == "40"
    assert ok.data.metrics["R"] == pytest.approx(0.97)
    assert ok.data.tags["gspknn.dataset_id"] == "abc123"
    assert len(ok.data.tags["mlflow.source.git.commit"]) >= 40
    assert [a.path for a in client.list_artifacts(ok.info.run_id)] == ["table.csv"]
