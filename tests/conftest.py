"""Shared fixtures: the repository's configs, a small synthetic map, a workflow sandbox."""

from __future__ import annotations

import copy
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from gspknn.config import validate_config

REPO = Path(__file__).resolve().parents[1]


# the longest files, longest first (`pytest --durations=0` summed per file, 2026-12-17: about
# 360 s and 105 s of the suite's 720 s of test time on two workers)
LONGEST_FIRST = ("test_workflow.py", "test_dem_terrain.py")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The longest test files first: under pytest-xdist (one file per worker, in collection
    order with --no-loadscope-reorder) the quick campaign of test_workflow.py then runs beside
    all the others instead of after them."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


def deep_update(base: dict, over: dict) -> dict:
    """Snakemake's merge of --configfile over configfile: recursive dict update."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_update(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def load_config(name: str = "config.yaml") -> dict:
    cfg = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    if name != "config.yaml":
        cfg = deep_update(cfg, yaml.safe_load((REPO / "config" / name).read_text()))
    return validate_config(cfg)


@pytest.fixture
def default_config() -> dict:
    return load_config()


@pytest.fixture
def quick_config() -> dict:
    return load_config("quick.yaml")


@pytest.fixture
def soil_table_path() -> Path:
    return REPO / "config" / "soils_table1.csv"


def copy_workflow(dest: Path) -> Path:
    """A copy of the workflow's own files (no results, no caches) to run Snakemake in."""
    for item in ("Snakefile", "workflow", "config", "envs", "gspknn/schemas"):
        src = REPO / item
        target = dest / item
        if src.is_dir():
            shutil.copytree(src, target, symlinks=True)
        else:
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, target)
    os.symlink("workflow/profiles", dest / "profiles")
    return dest


def snakemake_env() -> dict[str, str]:
    """The environment for a Snakemake subprocess: this interpreter's bin first on PATH, so
    that the rules' `gspknn` is this environment's."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


def run_snakemake(workdir: Path, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "snakemake", *args],
        cwd=workdir,
        env=snakemake_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
