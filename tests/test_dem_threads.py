"""Solvers driven from threads of one process (several co-simulations sharing a card): each gives
what it gives when run alone, bit for bit, on the CPU and, where there is one, on CUDA, where
each solver steps on a stream of its own (``gspknn.dem.solver``)."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import warp as wp

from gspknn.dem import Body, DemSolver, MicroParams, ParticleSpec, SolverSettings
from gspknn.dem.packing import lattice_particles, open_box

SPEC = ParticleSpec(radius=0.02, spread=0.2, density=2500.0)
MICRO = MicroParams(kn=2.0e6, ks=1.0e6, bn=120.0, bs=40.0, mu=0.4, mu_r=0.05, cohesion=1e4)
DEVICES = ["cpu"] + (["cuda:0"] if wp.is_cuda_available() else [])


def _solver(device: str, seed: int) -> DemSolver:
    """A bed of 300 grains in an open box with a wheel-like cylinder pressed into it. On CUDA
    the particle kernel on a full list: its particle sums have a fixed order (the slot kernel's
    atomics do not)."""
    rng = np.random.default_rng(seed)
    side = 0.24
    x, r = lattice_particles((0, 0, 0), (side, side, np.inf), SPEC, 300, rng)
    top = float((x[:, 2] + r).max())
    wheel = Body("cylinder", (0.06, 0.12, top + 0.062), (0.06, 0.05, 0.0))
    settings = SolverSettings(substeps=5, contact_threads="particle", neighbour_list="full")
    if device == "cpu":
        settings = SolverSettings(substeps=5)
    return DemSolver(x, r, SPEC.density, MICRO, [*open_box(side, side, top, 0.04), wheel],
                     settings, device)  # fmt: skip


def _drive(s: DemSolver, exchanges: int = 24) -> dict[str, np.ndarray]:
    """Exchange steps as a co-simulation makes them: prescribe the wheel's pose and twist,
    step, read its reaction back; the positions read now and then (the patch scans)."""
    wheel = s.nb - 1
    x0 = s.body_positions()[wheel].copy()
    forces = []
    for k in range(exchanges):
        t = (k + 1) * 5 * s.substeps * s.dt
        pos = x0 + np.array([0.5 * t, 0.0, -2.0 * t])
        q = np.array([0.0, 0.0, 0.0, 1.0])
        s.set_body_states([wheel], pos[None], q[None], [[0.5, 0.0, -2.0]], [[0.0, 8.0, 0.0]])
        s.reset_body_forces()
        s.step(5)
        forces.append(s.body_forces(reset=False)[0][wheel])
        if k % 4 == 3:
            s.positions()
    return {
        "x": s.positions(),
        "v": s.velocities(),
        "w": s.angular_velocities(),
        "wheel_force": np.array(forces),
    }


@pytest.mark.parametrize("device", DEVICES)
def test_solvers_in_threads_give_their_runs_alone(device: str) -> None:
    seeds = (3, 4, 5)
    alone = [_drive(_solver(device, seed)) for seed in seeds]
    together: list[dict | None] = [None] * len(seeds)
    errors: list[BaseException] = []
    start = threading.Barrier(len(seeds))

    def run(k: int) -> None:
        try:
            s = _solver(device, seeds[k])
            start.wait()
            together[k] = _drive(s)
        except BaseException as err:
            errors.append(err)
            start.abort()

    threads = [threading.Thread(target=run, args=(k,)) for k in range(len(seeds))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    for a, b in zip(alone, together, strict=True):
        for key in ("x", "v", "w"):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        # the wheel pushed into the bed carries load, and each run its own
        assert np.abs(a["wheel_force"]).max() > 10.0
        if device == "cpu":
            np.testing.assert_array_equal(a["wheel_force"], b["wheel_force"])
        else:  # a body's reaction is an atomic sum: its order varies
            np.testing.assert_allclose(a["wheel_force"], b["wheel_force"], rtol=1e-4, atol=1e-3)
    assert not np.array_equal(alone[0]["x"], alone[1]["x"])


@pytest.mark.parametrize("device", DEVICES)
def test_each_cuda_solver_has_a_stream_of_its_own(device: str) -> None:
    a, b = _solver(device, 3), _solver(device, 3)
    if device == "cpu":
        assert a.stream is None and b.stream is None
    else:
        assert a.stream is not None and a.stream != b.stream
        assert a.stream != wp.get_device(device).null_stream


COLD_START = """
import threading
import warp._src.context as C
from gspknn.dem import DemSolver, MicroParams, ParticleSpec
from gspknn.dem.packing import lattice_particles, open_box
import numpy as np

made = []
init = C.Runtime.__init__
def counting_init(self, *a, **k):
    made.append(1)
    init(self, *a, **k)
C.Runtime.__init__ = counting_init
spec = ParticleSpec(radius=0.02, spread=0.2, density=2500.0)
start = threading.Barrier(4)
def run():
    x, r = lattice_particles((0, 0, 0), (0.12, 0.12, np.inf), spec, 40, np.random.default_rng(1))
    start.wait()
    s = DemSolver(x, r, 2500.0, MicroParams(), open_box(0.12, 0.12, 0.3, 0.04), device="cpu")
    s.step(2)
threads = [threading.Thread(target=run) for _ in range(4)]
[t.start() for t in threads]
[t.join() for t in threads]
print("runtimes", len(made))
"""


def test_threads_starting_cold_share_one_warp_runtime() -> None:
    """Warp initialises itself lazily and without a lock: solvers built in threads of a fresh
    process, none of which has touched Warp, must still make one runtime (two runtimes, each
    with its own devices and streams, broke a threaded co-simulation on CUDA)."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", COLD_START], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "runtimes 1" in out.stdout, out.stdout


def test_a_dropped_cuda_solver_is_freed_by_the_next_call(monkeypatch) -> None:
    """The garbage collector may drop a CUDA solver in any thread, even one capturing a graph:
    its device objects wait in ``_RELEASED`` until a solver call frees them under the lock,
    its stream idle first (here a CPU solver posing as a CUDA one, the wait recorded)."""
    import gc
    import weakref

    import gspknn.dem.solver as solver_module

    waited = []
    monkeypatch.setattr(solver_module.wp, "synchronize_stream", waited.append)
    s = _solver("cpu", 3)
    stream = object()
    s.stream = stream
    x = weakref.ref(s.x)
    del s
    gc.collect()
    assert x() is not None and len(solver_module._RELEASED) == 1
    _solver("cpu", 4).contact_counts()  # a solver call: frees what was handed over
    assert waited == [stream] and not solver_module._RELEASED
    gc.collect()
    assert x() is None


@pytest.mark.parametrize("first", ["waiting", "capturing"])
def test_a_graph_capture_and_a_wait_on_a_stream_never_overlap(first: str) -> None:
    """Warp refuses to wait on a stream while a capture is open on the device: the gate lets a
    capture open only once the waits have ended, and a wait begin only once no capture is
    open; waits overlap each other."""
    import time

    from gspknn.dem.solver import _CaptureGate

    gate, log = _CaptureGate(), []
    second = "capturing" if first == "waiting" else "waiting"

    def hold(side: str, delay: float) -> None:
        time.sleep(delay)
        with getattr(gate, side)():
            log.append(f"{side} in")
            time.sleep(0.2)
            log.append(f"{side} out")

    threads = [threading.Thread(target=hold, args=a) for a in ((first, 0.0), (second, 0.05))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert log == [f"{first} in", f"{first} out", f"{second} in", f"{second} out"]
    log.clear()
    threads = [threading.Thread(target=hold, args=("waiting", 0.05 * k)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert log[:2] == ["waiting in", "waiting in"]


def test_every_solver_call_touches_device_memory_on_its_stream(monkeypatch) -> None:
    """A CUDA solver's work runs on its own stream, so a copy, read-back or launch issued on the
    device's default stream instead would not be ordered with it (a read of stale values, a
    write under a running kernel). Every call of the solver's interface must therefore touch
    device memory inside ``_stream_scope``, which holds ``_DEVICE_LOCK`` (on CPU too): here
    each Warp entry point the solver uses records whether the lock is held."""
    import gspknn.dem.solver as solver_module

    s = _solver("cpu", 3)
    wheel = s.nb - 1
    outside: list[str] = []

    def watched(fn):
        def call(*a, **k):
            if not solver_module._DEVICE_LOCK._is_owned():
                outside.append(fn.__qualname__)
            return fn(*a, **k)

        return call

    for owner, name in [
        (wp.array, "numpy"), (wp.array, "assign"), (wp.array, "zero_"), (wp.array, "fill_"),
        (wp, "copy"), (wp, "clone"), (wp, "launch"), (wp.Launch, "launch"),
        (wp.utils, "array_sum"),
    ]:  # fmt: skip
        monkeypatch.setattr(owner, name, watched(getattr(owner, name)))
    calls = {
        "set_body_dynamics": lambda: s.set_body_dynamics(wheel, mass=5.0, damping=1.0),
        "set_body_load": lambda: s.set_body_load(wheel, -20.0, reset_velocity=True),
        "set_body_velocity": lambda: s.set_body_velocity(wheel, (0.1, 0.0, 0.0), (0, 2.0, 0)),
        "set_body_pose": lambda: s.set_body_pose(wheel, position=s.body_positions()[wheel]),
        "set_body_states": lambda: _drive(s, exchanges=2),
        "step": lambda: s.step(2),
        "state reads": lambda: (s.positions(), s.velocities(), s.kinetic_energy()),
        "body reads": lambda: (s.body_positions(), s.body_velocities(), s.body_forces()),
        "set_velocities": lambda: s.set_velocities(np.zeros((s.n, 3))),
        "relocate_particles": lambda: s.relocate_particles(s.positions(), [0]),
        "contact_forces": lambda: (s.contact_forces(), s.contact_counts()),
        "snapshot and restore": lambda: s.restore(s.snapshot()),
        "set_micro": lambda: s.set_micro(MICRO),
    }
    for what, call in calls.items():
        outside.clear()
        call()
        assert not outside, f"{what}: {outside} ran outside the solver's stream scope"
    s.step(2)  # and the solver still steps after all of it


def test_a_solver_counts_what_it_waited_for() -> None:
    """``DemSolver.waits``: CPU solvers stepping in two threads take turns at the lock, so
    together they wait for it about as long as they step side by side (one runs its kernels
    while the other waits); on CPU no call waits on a stream."""
    import time

    solvers = [_solver("cpu", seed) for seed in (3, 4)]
    for s in solvers:
        s.step(2)  # the launches recorded, the graphs (if any) built
    before = [dict(s.waits) for s in solvers]
    start = threading.Barrier(2)
    spans: list[float] = [0.0, 0.0]

    def run(k: int) -> None:
        start.wait()
        t0 = time.perf_counter()
        solvers[k].step(300)
        spans[k] = time.perf_counter() - t0

    threads = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    lock = sum(s.waits["lock"] - b["lock"] for s, b in zip(solvers, before, strict=True))
    assert lock > 0.25 * min(spans), (lock, spans)
    assert all(s.waits["stream"] == 0.0 for s in solvers)
