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


def test_writes_wait_for_the_store_lock(tmp_path) -> None:
    """A job that logs blocks while another holds the store's lock, then records its run."""
    import threading

    from mlflow.tracking import MlflowClient

    from gspknn.tracking import store_lock

    uri = f"sqlite:///{tmp_path}/mlflow.db"
    cfg = {"enabled": True, "uri": uri, "experiment": "test"}

    def log_one() -> None:
        with tracked_run(cfg, "waiting", params={"a": 1}) as run:
            run.log_metrics({"R": 0.5})

    with store_lock(uri):
        worker = threading.Thread(target=log_one)
        worker.start()
        worker.join(timeout=1.0)
        assert worker.is_alive(), "the run was written while the lock was held"
        assert not (tmp_path / "mlflow.db").exists()
    worker.join(timeout=60)
    assert not worker.is_alive()
    exp = MlflowClient(tracking_uri=uri).get_experiment_by_name("test")
    (run,) = MlflowClient(tracking_uri=uri).search_runs([exp.experiment_id])
    assert run.info.status == "FINISHED" and run.data.metrics["R"] == 0.5


def _log_runs(uri: str, worker: int, n: int) -> None:
    cfg = {"enabled": True, "uri": uri, "experiment": "concurrent"}
    for i in range(n):
        with tracked_run(cfg, f"w{worker} r{i}", params={"worker": worker, "i": i}) as run:
            run.log_metrics({"R": worker + i / 100})
            run.set_tags({"gspknn.worker": str(worker)})


def test_concurrent_jobs_share_one_store(tmp_path) -> None:
    """Four processes logging at once into a new store: one experiment, every run whole."""
    import multiprocessing as mp

    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path}/mlflow.db"
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_log_runs, args=(uri, w, 8)) for w in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=240)
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    client = MlflowClient(tracking_uri=uri)
    (exp,) = [e for e in client.search_experiments() if e.name == "concurrent"]
    runs = client.search_runs([exp.experiment_id], max_results=1000)
    assert len(runs) == 32 and {r.info.status for r in runs} == {"FINISHED"}
    for r in runs:
        w, i = int(r.data.params["worker"]), int(r.data.params["i"])
        assert r.data.metrics["R"] == pytest.approx(w + i / 100)
        assert r.data.tags["gspknn.worker"] == str(w)
