"""Experiment tracking with MLflow on a SQLite store (no server; MLflow 3 deprecates files).

Stages call :func:`tracked_run` around their work::

    with tracked_run(tracking, "pknn gs_660", params=..., dataset_id=...) as run:
        ...
        run.log_metrics({"R": 0.97})
        run.log_artifact("results/models/pknn.skops")

With tracking disabled the same calls do nothing, so stages never branch on it.

SQLite takes one writer at a time, and two MLflow clients writing at once fail with "database
is locked" or race to create the experiment. Every call on a SQLite store therefore holds an
advisory lock (``fcntl.flock``) on ``<store>.lock`` beside the database, for the length of that
call only: jobs that log run side by side and queue only for their writes, which last
milliseconds, instead of the whole job.
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import subprocess
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


def git_commit(cwd: str | Path | None = None) -> str | None:
    """The checked-out commit (with ``-dirty`` when the tree has changes), or None outside git."""
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=cwd,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return f"{sha}-dirty" if dirty else sha


def _flatten(params: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    out: dict[str, str] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, f"{name}."))
        else:
            out[name] = str(value)[:6000]
    return out


def _sqlite_path(uri: str) -> Path | None:
    return Path(uri.removeprefix("sqlite:///")) if uri.startswith("sqlite:///") else None


@contextlib.contextmanager
def store_lock(uri: str) -> Iterator[None]:
    """Hold the store's write lock (an exclusive ``flock`` on ``<db>.lock``); not reentrant.

    A no-op for stores other than SQLite files (a tracking server serialises its own writes).
    The lock is released by the kernel if the holder dies, so a killed job never wedges others.
    """
    db = _sqlite_path(uri)
    if db is None:
        yield
        return
    db.parent.mkdir(parents=True, exist_ok=True)
    with open(db.with_name(db.name + ".lock"), "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


class TrackedRun:
    """A handle on one MLflow run (or a no-op when tracking is off).

    Each method is one write to the store, made under the store's lock.
    """

    def __init__(
        self,
        client: Any | None,
        run_id: str | None,
        lock: Callable[[], contextlib.AbstractContextManager[None]] = contextlib.nullcontext,
    ):
        self._client, self.run_id, self._lock = client, run_id, lock

    @property
    def active(self) -> bool:
        return self._client is not None

    def _log_batch(self, **entities: Any) -> None:
        # one transaction per call; MLflow caps a batch at 100 params and 1000 metrics
        from mlflow.entities import Metric, Param, RunTag

        params = [Param(k, v) for k, v in entities.get("params", {}).items()]
        metrics = [Metric(k, v, ts, step) for k, v, ts, step in entities.get("metrics", [])]
        tags = [RunTag(k, v) for k, v in entities.get("tags", {}).items()]
        for i in range(0, max(len(params), len(metrics), len(tags)), 100):
            self._client.log_batch(
                self.run_id,
                metrics=metrics[i : i + 100],
                params=params[i : i + 100],
                tags=tags[i : i + 100],
            )

    def log_params(self, params: Mapping[str, Any]) -> None:
        if self.active:
            with self._lock():
                self._log_batch(params=_flatten(params))

    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        if self.active:
            ts = int(time.time() * 1000)
            rows = [(k, float(v), ts, step or 0) for k, v in metrics.items()]
            with self._lock():
                self._log_batch(metrics=rows)

    def log_artifact(self, path: str | Path) -> None:
        if self.active:
            with self._lock():
                self._client.log_artifact(self.run_id, str(path))

    def set_tags(self, tags: Mapping[str, str]) -> None:
        if self.active:
            with self._lock():
                self._log_batch(tags=dict(tags))


@contextlib.contextmanager
def tracked_run(
    tracking: Mapping[str, Any],
    run_name: str,
    *,
    params: Mapping[str, Any] | None = None,
    dataset_id: str | None = None,
    tags: Mapping[str, str] | None = None,
) -> Iterator[TrackedRun]:
    """Open an MLflow run per the ``tracking`` config section; mark it FAILED on an exception.

    Logs the run name, flattened params, the dataset content id (tag ``gspknn.dataset_id``)
    and the git commit (MLflow's own ``mlflow.source.git.commit`` tag).
    """
    if not tracking.get("enabled", False):
        yield TrackedRun(None, None)
        return
    from mlflow.tracking import MlflowClient

    uri = tracking["uri"]
    db = _sqlite_path(uri)
    logging.getLogger("alembic").setLevel(logging.WARNING)
    all_tags = {"mlflow.runName": run_name, **(tags or {})}
    commit = git_commit()
    if commit:
        all_tags["mlflow.source.git.commit"] = commit
    if dataset_id:
        all_tags["gspknn.dataset_id"] = dataset_id

    def lock() -> contextlib.AbstractContextManager[None]:
        return store_lock(uri)

    # the client's first call creates or migrates the schema: under the lock, like every write
    with lock():
        client = MlflowClient(tracking_uri=uri)
        exp = client.get_experiment_by_name(tracking["experiment"])
        if exp is None:
            # beside the SQLite file; a tracking server picks its own artifact store
            artifacts = (db.parent / "mlartifacts").resolve().as_uri() if db else None
            exp_id = client.create_experiment(tracking["experiment"], artifact_location=artifacts)
        else:
            exp_id = exp.experiment_id
        run = client.create_run(exp_id, run_name=run_name, tags=all_tags)
    handle = TrackedRun(client, run.info.run_id, lock)
    handle.log_params(params or {})
    log.info("MLflow run %s (%s) in %s", run_name, run.info.run_id, uri)
    status = "FAILED"
    try:
        yield handle
        status = "FINISHED"
    finally:
        with lock():
            client.set_terminated(run.info.run_id, status=status)
