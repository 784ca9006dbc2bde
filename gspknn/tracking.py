"""Experiment tracking with MLflow on a SQLite store (no server; MLflow 3 deprecates files).

Stages call :func:`tracked_run` around their work::

    with tracked_run(tracking, "pknn gs_660", params=..., dataset_id=...) as run:
        ...
        run.log_metrics({"R": 0.97})
        run.log_artifact("results/models/pknn.skops")

With tracking disabled the same calls do nothing, so stages never branch on it. Snakemake
rules that log declare ``resources: mlflow=1`` and the profile caps that resource at one, so
writes to the SQLite file are serialised.
"""

from __future__ import annotations

import contextlib
import logging
import subprocess
from collections.abc import Iterator, Mapping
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


class TrackedRun:
    """A handle on one MLflow run (or a no-op when tracking is off)."""

    def __init__(self, client: Any | None, run_id: str | None):
        self._client, self.run_id = client, run_id

    @property
    def active(self) -> bool:
        return self._client is not None

    def log_params(self, params: Mapping[str, Any]) -> None:
        if self.active:
            for key, value in _flatten(params).items():
                self._client.log_param(self.run_id, key, value)

    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        if self.active:
            for key, value in metrics.items():
                self._client.log_metric(self.run_id, key, float(value), step=step or 0)

    def log_artifact(self, path: str | Path) -> None:
        if self.active:
            self._client.log_artifact(self.run_id, str(path))

    def set_tags(self, tags: Mapping[str, str]) -> None:
        if self.active:
            for key, value in tags.items():
                self._client.set_tag(self.run_id, key, value)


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
    if uri.startswith("sqlite:///"):
        Path(uri.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
    logging.getLogger("alembic").setLevel(logging.WARNING)
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(tracking["experiment"])
    if exp is None:
        artifacts = Path(uri.removeprefix("sqlite:///")).parent / "mlartifacts"
        exp_id = client.create_experiment(
            tracking["experiment"], artifact_location=artifacts.resolve().as_uri()
        )
    else:
        exp_id = exp.experiment_id
    all_tags = {"mlflow.runName": run_name, **(tags or {})}
    commit = git_commit()
    if commit:
        all_tags["mlflow.source.git.commit"] = commit
    if dataset_id:
        all_tags["gspknn.dataset_id"] = dataset_id
    run = client.create_run(exp_id, run_name=run_name, tags=all_tags)
    handle = TrackedRun(client, run.info.run_id)
    handle.log_params(params or {})
    log.info("MLflow run %s (%s) in %s", run_name, run.info.run_id, uri)
    status = "FAILED"
    try:
        yield handle
        status = "FINISHED"
    finally:
        client.set_terminated(run.info.run_id, status=status)
