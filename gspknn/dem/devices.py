"""Which CUDA device a DEM job takes when several jobs run at once.

``device: auto`` resolves, in order:

1. no CUDA device visible: ``cpu``;
2. one visible device: ``cuda:0``. This is the cluster case: with the SLURM profile a GPU job
   asks for ``gres=gpu:1`` and SLURM shows it only its own card (``CUDA_VISIBLE_DEVICES``), so
   every job's ``cuda:0`` is a different GPU;
3. several visible devices (``snakemake -jN`` on one multi-GPU machine): the process claims the
   first device ``i`` whose lock file ``gspknn-gpu-<i>.lock`` (in ``$GSPKNN_GPU_LOCK_DIR``, by
   default the temp directory) it can lock exclusively (``fcntl.flock``), and holds the lock
   until it exits, so concurrent jobs spread one per GPU; a job that finds every device
   claimed shares one, chosen by its process id (round robin).

An explicit device (``cpu``, ``cuda:1``) is used as given. The lock is advisory and dies with
the process, so a killed job frees its GPU.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

_HELD: dict[int, int] = {}  # device index -> open file descriptor of its lock


def lock_dir() -> Path:
    return Path(os.environ.get("GSPKNN_GPU_LOCK_DIR") or tempfile.gettempdir())


def claim_device(n_devices: int, directory: str | Path | None = None) -> int:
    """Index of the CUDA device this process should use among ``n_devices`` (rule 3 above).
    Claiming again in the same process returns the device already held."""
    if n_devices < 1:
        raise ValueError(f"n_devices must be >= 1, got {n_devices}")
    if _HELD:
        return next(iter(_HELD))
    d = Path(directory) if directory is not None else lock_dir()
    d.mkdir(parents=True, exist_ok=True)
    for i in range(n_devices):
        fd = os.open(d / f"gspknn-gpu-{i}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        _HELD[i] = fd
        return i
    return os.getpid() % n_devices


def release_devices() -> None:
    """Give back the device lock this process holds (it also goes when the process ends)."""
    for fd in _HELD.values():
        os.close(fd)
    _HELD.clear()


def auto_device(n_cuda: int, directory: str | Path | None = None) -> str:
    """The Warp device name ``auto`` stands for, given the number of visible CUDA devices."""
    if n_cuda <= 0:
        return "cpu"
    if n_cuda == 1:
        return "cuda:0"
    return f"cuda:{claim_device(n_cuda, directory)}"
