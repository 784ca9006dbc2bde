"""CUDA device choice of concurrent DEM jobs (gspknn.dem.devices), exercised on CPU."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from gspknn.dem import devices


@pytest.fixture(autouse=True)
def _fresh():
    devices.release_devices()
    yield
    devices.release_devices()


def test_no_gpu_is_cpu_and_one_gpu_is_cuda0(tmp_path) -> None:
    assert devices.auto_device(0, tmp_path) == "cpu"
    assert devices.auto_device(1, tmp_path) == "cuda:0"
    assert not list(tmp_path.iterdir())  # no lock needed for a single visible device


def test_concurrent_jobs_take_distinct_gpus_and_a_killed_job_frees_its_own(tmp_path) -> None:
    assert devices.auto_device(3, tmp_path) == "cuda:0"  # this process holds GPU 0
    code = (
        "import sys, time; from gspknn.dem.devices import auto_device;"
        f"print(auto_device(3, {str(tmp_path)!r}), flush=True); time.sleep(float(sys.argv[1]))"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    holders = [
        subprocess.Popen(
            [sys.executable, "-c", code, "30"], stdout=subprocess.PIPE, text=True, env=env
        )
        for _ in range(2)
    ]
    try:
        got = sorted(h.stdout.readline().strip() for h in holders)
        assert got == ["cuda:1", "cuda:2"]
        # every GPU held: a fourth job shares one, chosen by its pid
        third = subprocess.run(
            [sys.executable, "-c", code.replace("print(", "import os; print(os.getpid(), "), "0"],
            capture_output=True,
            text=True,
            env=env,
        )
        pid, dev = third.stdout.split()
        assert dev == f"cuda:{int(pid) % 3}"
    finally:
        for h in holders:
            h.kill()
            h.wait()
    # the killed holders' GPUs are free again
    again = subprocess.run(
        [sys.executable, "-c", code, "0"], capture_output=True, text=True, env=env
    )
    assert again.stdout.strip() == "cuda:1"


def test_a_process_keeps_its_device(tmp_path) -> None:
    first = devices.claim_device(4, tmp_path)
    assert devices.claim_device(4, tmp_path) == first
    with pytest.raises(ValueError):
        devices.claim_device(0, tmp_path)
