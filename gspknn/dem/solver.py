"""DEM solver: Verlet neighbour lists over a cell grid, symplectic Euler integration,
rigid bodies with prescribed (or load-controlled) motion, the time-step criterion and the
blow-up guard.

One step runs ``substeps`` x (contact forces, particle integration, body update) and then the
guard, all on the device. The guard flags non-finite states, speeding grains and skin overruns,
and it schedules a neighbour rebuild (a fresh cell grid and Verlet list, with its skin) on the
device whenever a particle or body has used ``rebuild_fraction`` of its skin budget; the rebuild
runs before the next step as a conditional branch. The host reads the guard's status back once
every ``check_interval`` steps and raises what it flagged, so a step never waits on the host.
On CUDA the ``check_interval`` steps between two read-backs are one CUDA graph (the rebuild a
conditional node in it); on CPU the same pre-recorded launches run directly (``use_graphs``
captures them there too, into Warp's CPU graphs, which replay them bit for bit). A failed
capture warns and falls back to direct launches.

Streams and threads. On CUDA every solver issues its work on a stream of its own, so that
several solvers driven from threads of one process (several co-simulations sharing a card) can
run their kernels side by side; separate processes only take turns on a card. (On an H100 this
bought no throughput: one co-simulation already keeps the card busy, and four in threads made
0.91 of its simulated seconds per wall second together; README, performance.) Warp's current stream
is one per device and process, so a solver sets it to its own under a process-wide lock for
each of its calls (``_on_stream``) and waits for its results (``_fetch``, the guard's read-back
at every ``check``) on its own stream with the lock released.

Time step (stated criterion). For the stiffest pair mode of the smallest particle,

    dt_crit = C_CRIT * sqrt(m_min / k_eff) * (sqrt(1 + zeta^2) - zeta),   C_CRIT = 0.5,
    k_eff = max(kn, 3.5 ks, 1.4 mu_r^2 kn),

where 3.5 = 1 + r^2 m / I couples the tangential spring with rotation (I = 2/5 m r^2), the last
term is the rolling spring, and zeta is the largest pair damping ratio,
zeta_n = bn / (2 sqrt(kn m_min / 2)), zeta_t = bs / (2 sqrt(ks m_min / 7)). A free pair is stable
up to C = sqrt(2); collective modes of a dense packing are stiffer: a loaded dense shear sample
(100 kPa, kn 2e6-1e7) ran at C = 1.0 and blew up at C = 1.4, so C_CRIT = 0.5 keeps a factor of
two. An explicitly requested dt above dt_crit raises ValueError; the default dt is
``dt_fraction`` (0.5) x dt_crit.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import math
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, NamedTuple

import numpy as np
import warp as wp

from .contact import (
    ADHESION_RANGE,
    BODY_BOX,
    BODY_CYLINDER,
    BODY_PLANE,
    ROLLING_DAMPING_RATIO,
    Material,
    body_closest,
    contact_forces,
    contact_forces_slots,
)
from .params import MicroParams, validate_radii_density

wp.set_module_options({"enable_backward": False})

C_CRIT = 0.5
"""Safety constant of the critical time step (see the module docstring)."""
CELL_CAPACITY = 24
"""Particles a bucket of the cell grid holds: a cell 2 r_max + skin wide holds about 3 grains
of a settled bed and 8 at most of the smallest ones; a full bucket stops the run."""
CELLS_PER_PARTICLE = 2
"""Buckets of the cell grid per particle, at most (beyond, distant cells share buckets)."""

BODY_KINDS = {"plane": int(BODY_PLANE), "box": int(BODY_BOX), "cylinder": int(BODY_CYLINDER)}

# guard flags (int slots) and values (float slots)
_FLAG_NONFINITE, _FLAG_SPEED, _FLAG_SKIN, _FLAG_OVERFLOW, _FLAG_REBUILD = 0, 1, 2, 3, 4
_FLAG_BODY_SKIN, _FLAG_CELL_OVERFLOW = 5, 6
_FLAG_COUNT = 7
_VAL_SPEED, _VAL_DISP, _VAL_BODY_DISP, _VAL_COUNT = 0, 1, 2, 3
# the packed status of a check (gather_status): flags, values, kinetic energy, rebuilds so far,
# then each body's summed force and torque (6 per body)
_ST_VALUES = _FLAG_COUNT
_ST_ENERGY = _FLAG_COUNT + _VAL_COUNT
_ST_REBUILDS = _ST_ENERGY + 1
_ST_BODIES = _ST_REBUILDS + 1

_DEVICE_LOCK = threading.RLock()
"""Held while a solver's call has its stream as the device's current one (module docstring);
on CPU, where a Warp kernel runs in the calling thread, while a solver launches (concurrent
CPU kernels of one process are not safe in Warp)."""


class _CaptureGate:
    """Keeps graph captures and waits on streams apart. Warp refuses to wait on any stream of a
    device while a graph capture is open on it, and a solver waits on its stream without
    ``_DEVICE_LOCK`` (which a capture holds): so a capture opens only while no solver waits, and
    a wait begins only while no capture is open (many waits at once)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._open = {"waits": 0, "captures": 0}

    @contextlib.contextmanager
    def _side(self, mine: str, other: str) -> Iterator[None]:
        with self._cond:
            self._cond.wait_for(lambda: self._open[other] == 0)
            self._open[mine] += 1
        try:
            yield
        finally:
            with self._cond:
                self._open[mine] -= 1
                self._cond.notify_all()

    def waiting(self) -> contextlib.AbstractContextManager[None]:
        return self._side("waits", "captures")

    def capturing(self) -> contextlib.AbstractContextManager[None]:
        return self._side("captures", "waits")


_CAPTURE_GATE = _CaptureGate()

_RELEASED: list[dict[str, Any]] = []
"""The device objects (arrays, stream, graphs) of dropped CUDA solvers: freed by the next solver
call, under ``_DEVICE_LOCK``, so that Warp never frees device memory or destroys a stream beside
another thread's launches, nor inside a graph capture. What is left is freed at exit."""
atexit.register(_RELEASED.clear)


def _free_released() -> None:
    """Free what dropped solvers handed over (``_RELEASED``), each stream idle first; under
    ``_DEVICE_LOCK``, outside any capture (so no wait is refused)."""
    while _RELEASED:
        held = _RELEASED.pop()
        wp.synchronize_stream(held["stream"])
        held.clear()


def _on_stream(method: Callable) -> Callable:
    """Run a ``DemSolver`` method with the solver's stream current, under ``_DEVICE_LOCK``."""

    @functools.wraps(method)
    def wrapper(self: DemSolver, *args: Any, **kwargs: Any) -> Any:
        with self._stream_scope():
            return method(self, *args, **kwargs)

    return wrapper


class DemError(RuntimeError):
    """Base class of the DEM engine's run-time errors."""


class SimulationUnstable(DemError):
    """The simulation blew up; ``cause`` names why (non-finite state, speed, kinetic energy,
    neighbour skin). No result of such a run may be used."""

    def __init__(self, cause: str, message: str):
        super().__init__(f"DEM simulation unstable ({cause}): {message}")
        self.cause = cause


class NeighbourCapacityError(DemError):
    """A particle has more neighbours than the fixed slot capacity."""


def resolve_device(device: str | None = "auto") -> str:
    """``"auto"`` (or None): ``cpu`` without CUDA, else a CUDA device chosen so that concurrent
    jobs spread over the visible GPUs (``gspknn.dem.devices``); anything else as given."""
    with _DEVICE_LOCK:  # Warp's lazy initialisation is not safe from two threads at once
        wp.init()
    if device is None or device == "auto":
        from .devices import auto_device

        return auto_device(wp.get_cuda_device_count())
    return str(wp.get_device(device))


def particle_masses(radii: np.ndarray, density: float) -> np.ndarray:
    """m = 4/3 pi r^3 rho."""
    return 4.0 / 3.0 * math.pi * np.asarray(radii, dtype=np.float64) ** 3 * density


def critical_time_step(micro: MicroParams, m_min: float) -> float:
    """dt_crit = C_CRIT sqrt(m_min / k_eff) (sqrt(1 + zeta^2) - zeta) (module docstring)."""
    if not m_min > 0.0:
        raise ValueError(f"smallest particle mass must be positive, got {m_min}")
    k_eff = max(micro.kn, 3.5 * micro.ks, 1.4 * micro.mu_r**2 * micro.kn)
    zeta_n = micro.bn / (2.0 * math.sqrt(micro.kn * m_min / 2.0))
    zeta_t = micro.bs / (2.0 * math.sqrt(micro.ks * m_min / 7.0))
    zeta = max(zeta_n, zeta_t)
    return C_CRIT * math.sqrt(m_min / k_eff) * (math.sqrt(1.0 + zeta * zeta) - zeta)


@dataclass(frozen=True)
class SolverSettings:
    """Numerical settings of a DEM run (JSON-friendly)."""

    dt: float | None = None  # s; None: dt_fraction * dt_crit
    dt_fraction: float = 0.5  # fraction of dt_crit used when dt is None
    substeps: int = 10  # substeps per step (the guard runs after each step)
    check_interval: int = 1  # steps per read-back of the guard's status (one CUDA graph)
    skin: float = 0.4  # Verlet skin, fraction of the mean radius
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)  # m/s^2
    max_speed: float = 20.0  # m/s; faster particles stop the run
    max_kinetic_energy: float | None = None  # J; None: 0.5 M_total (max_speed / 4)^2
    # slots per particle; None: 24 (half) or 32 (full). A half list keeps the pairs j > i only,
    # but unevenly: a particle holds all its neighbours of higher index, so its longest lists
    # come near the full list's (12 against 16 in a settled bed, more under a wheel)
    neighbour_capacity: int | None = None
    neighbour_list: str = "auto"  # "full" | "half" | "auto" (full on CUDA, half on CPU)
    # threads of the contact kernel: "particle" (one per particle, looping over its slots),
    # "slot" (one per list slot, atomic sums: fills a GPU at tens of thousands of grains) or
    # "auto" (slot on CUDA, particle on CPU, where the particle kernel's sums are exact)
    contact_threads: str = "auto"
    rebuild_fraction: float = 0.5  # rebuild once a particle used this share of its skin budget
    # the steps between two read-backs as one captured graph: None on CUDA when the driver has
    # conditional graph nodes (CUDA 12.4+), True also on CPU (Warp's CPU graphs), False never
    use_graphs: bool | None = None

    def __post_init__(self) -> None:
        if self.dt is not None and not (math.isfinite(self.dt) and self.dt > 0.0):
            raise ValueError(f"time step must be positive, got {self.dt}")
        if not 0.0 < self.dt_fraction <= 1.0:
            raise ValueError(f"dt_fraction must lie in (0, 1], got {self.dt_fraction}")
        if (
            self.substeps < 1
            or self.check_interval < 1
            or (self.neighbour_capacity is not None and self.neighbour_capacity < 1)
        ):
            raise ValueError("substeps, check_interval and neighbour_capacity must be >= 1")
        if not 0.0 < self.rebuild_fraction <= 1.0:
            raise ValueError(f"rebuild_fraction must lie in (0, 1], got {self.rebuild_fraction}")
        if not self.skin > 0.0:
            raise ValueError(f"skin must be positive, got {self.skin}")
        if not self.max_speed > 0.0:
            raise ValueError(f"max_speed must be positive, got {self.max_speed}")
        if len(self.gravity) != 3:
            raise ValueError("gravity must have three components")
        if self.neighbour_list not in ("auto", "full", "half"):
            raise ValueError(f"neighbour_list must be auto, full or half: {self.neighbour_list!r}")
        if self.contact_threads not in ("auto", "particle", "slot"):
            raise ValueError(
                f"contact_threads must be auto, particle or slot: {self.contact_threads!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["gravity"] = list(self.gravity)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SolverSettings:
        d = dict(d)
        if "gravity" in d:
            d["gravity"] = tuple(float(g) for g in d["gravity"])
        return cls(**d)


@dataclass
class Body:
    """A rigid body with prescribed motion, optionally load-controlled along one axis.

    kind: ``plane`` (solid below its local z = 0 plane), ``box`` (``size`` = half extents) or
    ``cylinder`` (axis along local y, ``size`` = (radius, half width, -)). ``rotation`` is a
    quaternion (x, y, z, w). ``mu`` / ``mu_r`` None use the particle values; ``adhesive`` lets the
    particle cohesion act on this body. With ``mass > 0`` the body is free along ``load_axis``:
    m dv/dt = F_contact . axis + load - damping v (implicit in the damping), all other motion
    prescribed. The measured contact force and torque (about ``position``) are the reactions of
    the particles on the body.
    """

    kind: str
    position: Sequence[float] = (0.0, 0.0, 0.0)
    size: Sequence[float] = (0.0, 0.0, 0.0)
    rotation: Sequence[float] = (0.0, 0.0, 0.0, 1.0)
    velocity: Sequence[float] = (0.0, 0.0, 0.0)
    angular_velocity: Sequence[float] = (0.0, 0.0, 0.0)
    mu: float | None = None
    mu_r: float | None = None
    adhesive: bool = False
    load_axis: Sequence[float] = (0.0, 0.0, 1.0)
    load: float = 0.0
    mass: float = 0.0
    damping: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind not in BODY_KINDS:
            raise ValueError(f"body kind must be one of {sorted(BODY_KINDS)}, got {self.kind!r}")
        if self.kind == "box" and min(self.size) <= 0.0:
            raise ValueError(f"box half extents must be positive, got {tuple(self.size)}")
        if self.kind == "cylinder" and (self.size[0] <= 0.0 or self.size[1] <= 0.0):
            raise ValueError(f"cylinder radius and half width must be positive: {self.size}")
        for name in ("mu", "mu_r"):
            val = getattr(self, name)
            if val is not None and val < 0.0:
                raise ValueError(f"body {name} must be non-negative, got {val}")
        if self.mass < 0.0 or self.damping < 0.0:
            raise ValueError("body mass and damping must be non-negative")

    def bounding_radius(self, domain: float) -> float:
        if self.kind == "box":
            return float(np.linalg.norm(self.size))
        if self.kind == "cylinder":
            return float(math.hypot(self.size[0], self.size[1]))
        return domain


# --------------------------------------------------------------------------- kernels


@wp.func
def cell_coord(v: float) -> int:
    """Cell coordinate of a scaled position (floor, as ``wp.HashGrid``)."""
    return int(wp.floor(v))


@wp.func
def cell_of(p: wp.vec3, inv_cell: float) -> wp.vec3i:
    """Cell coordinates of a position."""
    return wp.vec3i(
        cell_coord(p[0] * inv_cell), cell_coord(p[1] * inv_cell), cell_coord(p[2] * inv_cell)
    )


@wp.func
def cell_bucket(cx: int, cy: int, cz: int, dims: wp.vec3i) -> int:
    """Bucket of a cell: the coordinates wrapped into the grid's dims (a spatial hash, as
    ``wp.HashGrid``: any position has a bucket, and cells a grid apart share one)."""
    bx = cx % dims[0]
    by = cy % dims[1]
    bz = cz % dims[2]
    if bx < 0:
        bx += dims[0]
    if by < 0:
        by += dims[1]
    if bz < 0:
        bz += dims[2]
    return (bz * dims[1] + by) * dims[0] + bx


@wp.kernel
def clear_cells(cell_count: wp.array[wp.int32]):
    cell_count[wp.tid()] = 0


@wp.kernel
def bin_particles(
    x: wp.array[wp.vec3],
    inv_cell: float,
    dims: wp.vec3i,
    cell_count: wp.array[wp.int32],
    cell_items: wp.array2d[wp.int32],
    flags: wp.array[wp.int32],
):
    """Drop each particle into its cell's bucket (slot order: the atomics')."""
    i = wp.tid()
    c = cell_of(x[i], inv_cell)
    b = cell_bucket(c[0], c[1], c[2], dims)
    slot = wp.atomic_add(cell_count, b, 1)
    if slot < cell_items.shape[1]:
        cell_items[b, slot] = i
    else:
        wp.atomic_add(flags, _FLAG_CELL_OVERFLOW, 1)


@wp.kernel
def sort_cells(cell_count: wp.array[wp.int32], cell_items: wp.array2d[wp.int32]):
    """Each bucket's particles in ascending index (insertion sort of a few entries), so that
    the neighbour lists do not depend on the order the atomics filled the buckets in."""
    b = wp.tid()
    m = wp.min(cell_count[b], cell_items.shape[1])
    for k in range(1, m):
        key = cell_items[b, k]
        j = k - 1
        while j >= 0:
            if cell_items[b, j] <= key:
                break
            cell_items[b, j + 1] = cell_items[b, j]
            j -= 1
        cell_items[b, j + 1] = key


@wp.func
def list_neighbour(
    i: int,
    j: int,
    c: int,
    n_old: int,
    nbr_old: wp.array2d[wp.int32],
    ht_old: wp.array2d[wp.vec3],
    hr_old: wp.array2d[wp.vec3],
    nbr: wp.array2d[wp.int32],
    ht: wp.array2d[wp.vec3],
    hr: wp.array2d[wp.vec3],
) -> int:
    """Put neighbour j into slot c of particle i's new list (if the list has room), with the
    histories its pair had in the old list (zero for a new pair); returns c + 1."""
    if c < nbr.shape[0]:
        nbr[c, i] = j
        h1 = wp.vec3(0.0)
        h2 = wp.vec3(0.0)
        for k in range(n_old):
            if nbr_old[k, i] == j:
                h1 = ht_old[k, i]
                h2 = hr_old[k, i]
        ht[c, i] = h1
        hr[c, i] = h2
    return c + 1


@wp.kernel
def build_neighbours(
    cell_count: wp.array[wp.int32],
    cell_items: wp.array2d[wp.int32],
    inv_cell: float,
    dims: wp.vec3i,
    n_particles: int,
    n_bodies: int,
    x: wp.array[wp.vec3],
    radius: wp.array[float],
    r_max: float,
    skin: float,
    body_kind: wp.array[wp.int32],
    body_x: wp.array[wp.vec3],
    body_q: wp.array[wp.quat],
    body_dims: wp.array[wp.vec3],
    body_adhesion: wp.array[float],
    half: int,
    nbr_old: wp.array2d[wp.int32],
    count_old: wp.array[wp.int32],
    ht_old: wp.array2d[wp.vec3],
    hr_old: wp.array2d[wp.vec3],
    nbr: wp.array2d[wp.int32],
    count: wp.array[wp.int32],
    ht: wp.array2d[wp.vec3],
    hr: wp.array2d[wp.vec3],
    x_ref: wp.array[wp.vec3],
    flags: wp.array[wp.int32],
):
    """Verlet list: particles with |x_i - x_j| < r_i + r_j + skin (only j > i when ``half``)
    and bodies closer than r_i + skin (+ adhesion gap); each history follows its neighbour
    index from the old list.

    The candidates are the buckets of the cells that the query box x_i +- (r_i + r_max + skin)
    touches, visited x fastest, then y, then z, each bucket in ascending index: the order of a
    ``wp.hash_grid_query`` over a ``wp.HashGrid`` of the same cell width, which the binning
    replaces: with the hash grid's build (a sort with scratch memory) in the conditional
    rebuild node, the graph failed to instantiate on an H100, the error CUDA gives for a
    memory node in a conditional body. A cell is visited once per axis even when the box
    spans more of them."""
    i = wp.tid()
    xi = x[i]
    ri = radius[i]
    cap = nbr.shape[0]
    c = int(0)  # noqa: UP018 (a Warp dynamic variable, counted in the loops)
    n_old = count_old[i]
    reach = wp.vec3(ri + r_max + skin)
    lo = cell_of(xi - reach, inv_cell)
    hi = cell_of(xi + reach, inv_cell)
    for a in range(3):
        if hi[a] - lo[a] >= dims[a]:
            hi[a] = lo[a] + dims[a] - 1
    for cz in range(lo[2], hi[2] + 1):
        for cy in range(lo[1], hi[1] + 1):
            for cx in range(lo[0], hi[0] + 1):
                b = cell_bucket(cx, cy, cz, dims)
                for s in range(wp.min(cell_count[b], cell_items.shape[1])):
                    j = cell_items[b, s]
                    if j > i or (j != i and half == 0):
                        cut = ri + radius[j] + skin
                        if wp.length_sq(x[j] - xi) < cut * cut:
                            c = list_neighbour(i, j, c, n_old, nbr_old, ht_old, hr_old, nbr, ht, hr)
    for b in range(n_bodies):
        dist, nrm, cp = body_closest(body_kind[b], body_x[b], body_q[b], body_dims[b], xi)
        cut = ri + skin + body_adhesion[b] * ADHESION_RANGE * ri
        if dist < cut:
            jb = n_particles + b
            c = list_neighbour(i, jb, c, n_old, nbr_old, ht_old, hr_old, nbr, ht, hr)
    if c > cap:
        wp.atomic_add(flags, _FLAG_OVERFLOW, 1)
        c = cap
    count[i] = c
    x_ref[i] = xi


@wp.kernel
def integrate_particles(
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    w: wp.array[wp.vec3],
    force: wp.array[wp.vec3],
    torque: wp.array[wp.vec3],
    inv_mass: wp.array[float],
    inv_inertia: wp.array[float],
    gravity: wp.vec3,
    dt: float,
):
    """Symplectic Euler: v += (F/m + g) dt, w += T/I dt, x += v dt (spheres: isotropic I)."""
    i = wp.tid()
    vi = v[i] + (force[i] * inv_mass[i] + gravity) * dt
    v[i] = vi
    w[i] = w[i] + torque[i] * (inv_inertia[i] * dt)
    x[i] = x[i] + vi * dt


@wp.kernel
def update_bodies(
    body_kind: wp.array[wp.int32],
    body_x: wp.array[wp.vec3],
    body_q: wp.array[wp.quat],
    body_v_set: wp.array[wp.vec3],
    body_omega: wp.array[wp.vec3],
    body_axis: wp.array[wp.vec3],
    body_load: wp.array[float],
    body_mass: wp.array[float],
    body_damping: wp.array[float],
    body_v_axis: wp.array[float],
    body_vel: wp.array[wp.vec3],
    body_force: wp.array2d[wp.vec3],
    body_torque: wp.array2d[wp.vec3],
    body_force_sum: wp.array[wp.vec3],
    body_torque_sum: wp.array[wp.vec3],
    body_rbound: wp.array[float],
    body_disp: wp.array[float],
    dt: float,
):
    """Sum and clear the measured reactions (over the accumulator rows), then move each body.

    Load-controlled axis a: v_a = (v_a + dt (F . a + load) / M) / (1 + dt c / M).
    """
    b = wp.tid()
    fb = wp.vec3(0.0)
    tb = wp.vec3(0.0)
    for k in range(body_force.shape[0]):
        fb = fb + body_force[k, b]
        tb = tb + body_torque[k, b]
        body_force[k, b] = wp.vec3(0.0)
        body_torque[k, b] = wp.vec3(0.0)
    body_force_sum[b] = body_force_sum[b] + fb
    body_torque_sum[b] = body_torque_sum[b] + tb
    vel = body_v_set[b]
    mass = body_mass[b]
    if mass > 0.0:
        a = body_axis[b]
        va = (body_v_axis[b] + dt * (wp.dot(fb, a) + body_load[b]) / mass) / (
            1.0 + dt * body_damping[b] / mass
        )
        body_v_axis[b] = va
        vel = vel + a * va
    body_vel[b] = vel
    q = body_q[b]
    om = body_omega[b]
    om_shape = om
    if body_kind[b] == BODY_CYLINDER:
        # spinning about its own axis leaves a cylinder's surface in place
        ax = wp.quat_rotate(q, wp.vec3(0.0, 1.0, 0.0))
        om_shape = om - ax * wp.dot(ax, om)
    body_disp[b] = body_disp[b] + (wp.length(vel) + wp.length(om_shape) * body_rbound[b]) * dt
    body_x[b] = body_x[b] + vel * dt
    if wp.length_sq(om) > 0.0:
        dq = wp.quat(om[0], om[1], om[2], 0.0) * q
        body_q[b] = wp.normalize(q + dq * (0.5 * dt))


@wp.kernel
def gather_status(
    flags: wp.array[wp.int32],
    values: wp.array[float],
    energy_sum: wp.array[float],
    rebuilds: wp.array[wp.int32],
    force_sum: wp.array[wp.vec3],
    torque_sum: wp.array[wp.vec3],
    n_bodies: int,
    out: wp.array[float],
):
    """One thread: the guard's flags and values, the kinetic energy, the rebuild count and the
    bodies' summed reactions, packed for a single read-back (layout ``_ST_*``); flags and
    values are cleared for the next check."""
    nf = flags.shape[0]
    nv = values.shape[0]
    for k in range(nf):
        out[k] = float(flags[k])
        flags[k] = 0
    for k in range(nv):
        out[nf + k] = values[k]
        values[k] = 0.0
    out[nf + nv] = energy_sum[0]
    out[nf + nv + 1] = float(rebuilds[0])
    for b in range(n_bodies):
        for k in range(3):
            out[nf + nv + 2 + 6 * b + k] = force_sum[b][k]
            out[nf + nv + 5 + 6 * b + k] = torque_sum[b][k]


@wp.kernel
def schedule_rebuild(
    flags: wp.array[wp.int32],
    values: wp.array[float],
    body_disp: wp.array[float],
    n_bodies: int,
    rebuild_body_disp: float,
    max_body_disp: float,
    check_bodies: int,
    need: wp.array[wp.int32],
):
    """One thread: ask for a neighbour rebuild (``need[0] = 1``) when the guard found a particle
    past its rebuild share of the skin or a body is past its own; with ``check_bodies``, flag a
    body that overran its whole budget. A request already standing is kept."""
    go = need[0]
    if flags[_FLAG_REBUILD] > 0:
        go = 1
    flags[_FLAG_REBUILD] = 0
    for b in range(n_bodies):
        d = body_disp[b]
        if d > rebuild_body_disp:
            go = 1
        if check_bodies != 0 and d > max_body_disp:
            flags[_FLAG_BODY_SKIN] = flags[_FLAG_BODY_SKIN] + 1
            values[_VAL_BODY_DISP] = wp.max(values[_VAL_BODY_DISP], d)
    need[0] = go


@wp.kernel
def adopt_neighbours(
    nbr_new: wp.array2d[wp.int32],
    count_new: wp.array[wp.int32],
    ht_new: wp.array2d[wp.vec3],
    hr_new: wp.array2d[wp.vec3],
    nbr: wp.array2d[wp.int32],
    count: wp.array[wp.int32],
    ht: wp.array2d[wp.vec3],
    hr: wp.array2d[wp.vec3],
):
    """Copy a freshly built Verlet list and its histories over the current one."""
    i = wp.tid()
    c = count_new[i]
    count[i] = c
    for k in range(c):
        nbr[k, i] = nbr_new[k, i]
        ht[k, i] = ht_new[k, i]
        hr[k, i] = hr_new[k, i]


@wp.kernel
def finish_rebuild(
    need: wp.array[wp.int32],
    body_disp: wp.array[float],
    n_bodies: int,
    rebuilds: wp.array[wp.int32],
):
    """One thread: clear the request and the bodies' skin use, count the rebuild."""
    need[0] = 0
    for b in range(n_bodies):
        body_disp[b] = 0.0
    rebuilds[0] = rebuilds[0] + 1


@wp.kernel
def apply_body_states(
    stage: wp.array2d[float],
    body_x: wp.array[wp.vec3],
    body_q: wp.array[wp.quat],
    body_v_set: wp.array[wp.vec3],
    body_vel: wp.array[wp.vec3],
    body_omega: wp.array[wp.vec3],
    body_disp: wp.array[float],
):
    """Scatter staged rows (body index, position, quaternion x y z w, velocity, angular
    velocity) onto the bodies; each jump from the integrated position is added to the body's
    skin budget."""
    j = wp.tid()
    b = int(stage[j, 0])
    p = wp.vec3(stage[j, 1], stage[j, 2], stage[j, 3])
    body_disp[b] = body_disp[b] + wp.length(p - body_x[b])
    body_x[b] = p
    body_q[b] = wp.quat(stage[j, 4], stage[j, 5], stage[j, 6], stage[j, 7])
    v = wp.vec3(stage[j, 8], stage[j, 9], stage[j, 10])
    body_v_set[b] = v
    body_vel[b] = v
    body_omega[b] = wp.vec3(stage[j, 11], stage[j, 12], stage[j, 13])


@wp.kernel
def guard_state(
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    w: wp.array[wp.vec3],
    x_ref: wp.array[wp.vec3],
    mass: wp.array[float],
    inv_inertia: wp.array[float],
    max_speed: float,
    max_disp: float,
    rebuild_disp: float,
    lookahead: float,
    flags: wp.array[wp.int32],
    values: wp.array[float],
    energy: wp.array[float],
):
    """Flag non-finite states, speeding particles, skin overruns and the need for a neighbour
    rebuild; per-particle kinetic energy.

    A rebuild is asked for when a particle has used ``rebuild_disp`` of its skin budget, or will
    at its present speed within ``lookahead`` seconds (one step): a grain falling fast through
    a deposit crosses more than the margin between the two thresholds in one step, and would
    otherwise overrun the whole budget before the rebuild that it asked for."""
    i = wp.tid()
    xi = x[i]
    vi = v[i]
    wi = w[i]
    if not (wp.isfinite(xi) and wp.isfinite(vi) and wp.isfinite(wi)):
        wp.atomic_add(flags, _FLAG_NONFINITE, 1)
        energy[i] = 0.0
    else:
        speed = wp.length(vi)
        if speed > max_speed:
            wp.atomic_add(flags, _FLAG_SPEED, 1)
            wp.atomic_max(values, _VAL_SPEED, speed)
        disp = wp.length(xi - x_ref[i])
        if disp + speed * lookahead > rebuild_disp:
            wp.atomic_add(flags, _FLAG_REBUILD, 1)
            if disp > max_disp:
                wp.atomic_add(flags, _FLAG_SKIN, 1)
                wp.atomic_max(values, _VAL_DISP, disp)
        energy[i] = 0.5 * mass[i] * wp.dot(vi, vi) + 0.5 * wp.dot(wi, wi) / inv_inertia[i]


# --------------------------------------------------------------------------- solver


def _quat_normalised(q: Sequence[float]) -> np.ndarray:
    a = np.asarray(q, dtype=np.float64)
    if a.shape != (4,) or not np.isfinite(a).all() or np.linalg.norm(a) == 0.0:
        raise ValueError(f"rotation must be a non-zero quaternion (x, y, z, w), got {q}")
    return a / np.linalg.norm(a)


class ContactForces(NamedTuple):
    """Forces (N) and torques (N m) on particles, and reactions on bodies (torque about each
    body's position)."""

    force: np.ndarray
    torque: np.ndarray
    body_force: np.ndarray
    body_torque: np.ndarray


@dataclass
class Snapshot:
    """A copy of the complete solver state (particles, contact histories, bodies, time)."""

    arrays: dict[str, wp.array] = field(default_factory=dict)
    time: float = 0.0
    n_steps: int = 0
    micro: MicroParams | None = None
    body_sizes: list[tuple[float, ...]] = field(default_factory=list)


class DemSolver:
    """A DEM system of spheres and rigid bodies on one Warp device.

    Args:
        positions: (n, 3) particle centres, m.
        radii: (n,) radii, m.
        density: particle density, kg/m^3.
        micro: contact micro-parameters.
        bodies: rigid bodies (walls, boxes, cylinders).
        settings: numerical settings.
        device: ``"auto"`` (CUDA when present), ``"cpu"``, ``"cuda:0"``, ...
        velocities: optional (n, 3) initial velocities, m/s.
        domain: optional (lo, hi) corners of the region the grains will occupy, where it
            exceeds their initial extent (a heap spreading over a floor): the cell grid is
            sized to it, so that spread-out grains do not crowd its wrapped buckets.
    """

    def __init__(
        self,
        positions: np.ndarray,
        radii: np.ndarray,
        density: float,
        micro: MicroParams,
        bodies: Sequence[Body] = (),
        settings: SolverSettings | None = None,
        device: str | None = "auto",
        velocities: np.ndarray | None = None,
        domain: tuple[Sequence[float], Sequence[float]] | None = None,
    ):
        self.settings = settings or SolverSettings()
        s = self.settings
        x0 = np.asarray(positions, dtype=np.float64)
        r = np.asarray(radii, dtype=np.float64)
        validate_radii_density(r, density)
        if x0.ndim != 2 or x0.shape != (r.size, 3) or not np.isfinite(x0).all():
            raise ValueError(f"positions must be a finite ({r.size}, 3) array, got {x0.shape}")
        if not isinstance(micro, MicroParams):
            raise TypeError("micro must be a MicroParams")
        self.device = resolve_device(device)
        is_cuda = wp.get_device(self.device).is_cuda
        # seconds this solver's calls spent waiting: for the lock (other threads' calls issuing
        # their work, or on CPU running it) and for its stream (the device's work on it)
        self.waits = {"lock": 0.0, "stream": 0.0}
        # CUDA: this solver's own stream (module docstring); the pinned read-back buffers
        with _DEVICE_LOCK:
            self.stream: wp.Stream | None = wp.Stream(self.device) if is_cuda else None
        self._pinned: dict[int, tuple[wp.array, wp.array]] = {}
        mode = s.neighbour_list if s.neighbour_list != "auto" else ("full" if is_cuda else "half")
        self.half = 1 if mode == "half" else 0
        threads = s.contact_threads
        self.slot_threads = threads == "slot" or (threads == "auto" and is_cuda)
        # the sums are atomic (pre-zeroed forces) with a half list or a thread per slot
        self._accumulate = bool(self.half or self.slot_threads)
        self.n = int(r.size)
        self.bodies = list(bodies)
        self.nb = len(self.bodies)
        self.density = float(density)
        self.radii = r.copy()
        self.masses = particle_masses(r, density)
        self.micro = micro
        self.dt_crit = critical_time_step(micro, float(self.masses.min()))
        if s.dt is not None:
            if s.dt > self.dt_crit:
                raise ValueError(
                    f"requested time step {s.dt:.3e} s exceeds the stable limit "
                    f"{self.dt_crit:.3e} s (C={C_CRIT} sqrt(m_min/k_eff) with damping correction)"
                )
            self.dt = float(s.dt)
        else:
            self.dt = s.dt_fraction * self.dt_crit
        self.substeps = int(s.substeps)
        self.r_max = float(r.max())
        self.skin = float(s.skin * r.mean())
        gap_pp = ADHESION_RANGE * 0.5 * self.r_max
        if self.skin <= 4.0 * gap_pp:
            raise ValueError("skin is too small compared to the adhesion range")
        # a pair missing from the list cannot reach interaction range while each particle moves
        # less than (skin - gap) / 2 and each body less than (skin - gap) minus that
        self.max_disp = 0.5 * (self.skin - gap_pp)
        self.max_body_disp = self.skin - ADHESION_RANGE * self.r_max - self.max_disp
        self.cell = 2.0 * self.r_max + self.skin
        self.time = 0.0
        self.n_steps = 0
        self._n_rebuilds = 0
        self.total_mass = float(self.masses.sum())
        self.max_ke = (
            s.max_kinetic_energy
            if s.max_kinetic_energy is not None
            else 0.5 * self.total_mass * (s.max_speed / 4.0) ** 2
        )

        dev = self.device
        inertia = 0.4 * self.masses * r**2
        vel0 = np.zeros_like(x0) if velocities is None else np.asarray(velocities, np.float64)
        if vel0.shape != x0.shape or not np.isfinite(vel0).all():
            raise ValueError("velocities must be a finite array shaped like positions")
        cap = int(s.neighbour_capacity or (24 if self.half else 32))
        self.capacity = cap
        with self._stream_scope(), wp.ScopedDevice(dev):
            self._allocate(x0, vel0, r, inertia, cap, micro, domain)

    def _allocate(
        self,
        x0: np.ndarray,
        vel0: np.ndarray,
        r: np.ndarray,
        inertia: np.ndarray,
        cap: int,
        micro: MicroParams,
        domain: tuple[Sequence[float], Sequence[float]] | None,
    ) -> None:
        """The device arrays, the cell grid, the material, the recorded launches and the graph
        cache (on the solver's stream)."""
        s = self.settings
        is_cuda = self.stream is not None
        n = self.n
        self.x = wp.array(x0, dtype=wp.vec3)
        self.v = wp.array(vel0, dtype=wp.vec3)
        self.w = wp.zeros(n, dtype=wp.vec3)
        self.f = wp.zeros(n, dtype=wp.vec3)
        self.t = wp.zeros(n, dtype=wp.vec3)
        self.x_ref = wp.array(x0, dtype=wp.vec3)
        self.r = wp.array(r, dtype=float)
        self.mass = wp.array(self.masses, dtype=float)
        self.inv_mass = wp.array(1.0 / self.masses, dtype=float)
        self.inv_inertia = wp.array(1.0 / inertia, dtype=float)
        self.energy = wp.zeros(n, dtype=float)
        # slot k of particle i is [k, i] in every kernel; on CUDA slot-major (coalesced
        # across threads), on CPU a transposed view of particle-major storage (one thread
        # walks its own slots, contiguous in memory)
        # the Verlet list with its histories, and the one a rebuild writes (from it) before
        # it is adopted
        self.nbr = self._slots(cap, n, wp.int32, -1)
        self.count = wp.zeros(n, dtype=wp.int32)
        self.ht = self._slots(cap, n, wp.vec3)
        self.hr = self._slots(cap, n, wp.vec3)
        self._nbr_new = self._slots(cap, n, wp.int32, -1)
        self._count_new = wp.zeros(n, dtype=wp.int32)
        self._ht_new = self._slots(cap, n, wp.vec3)
        self._hr_new = self._slots(cap, n, wp.vec3)
        self.mat = wp.zeros(1, dtype=Material)
        self.flags = wp.zeros(_FLAG_COUNT, dtype=wp.int32)
        self.values = wp.zeros(_VAL_COUNT, dtype=float)
        self.energy_sum = wp.zeros(1, dtype=float)
        self._status = wp.zeros(_ST_BODIES + 6 * self.nb, dtype=float)
        self._need = wp.full(1, 1, dtype=wp.int32)  # a rebuild before the next step
        self._rebuilds = wp.zeros(1, dtype=wp.int32)
        self._alloc_bodies()
        # the cell grid: the particles' extent plus margins, wrapped beyond it (a spatial
        # hash); at most about CELLS_PER_PARTICLE buckets per particle, at least 4 a side
        lo, hi = x0.min(axis=0), x0.max(axis=0)
        if domain is not None:  # the region the grains will spread over, if larger
            lo = np.minimum(lo, np.asarray(domain[0], dtype=np.float64))
            hi = np.maximum(hi, np.asarray(domain[1], dtype=np.float64))
        extent = np.maximum(hi - lo, self.cell) + 4.0 * self.cell
        dims = np.array([min(256, max(4, math.ceil(e / self.cell))) for e in extent])
        budget = max(64, CELLS_PER_PARTICLE * n)
        if dims.prod() > budget:
            dims = np.maximum(4, np.floor(dims * (budget / dims.prod()) ** (1 / 3)))
        self.cell_dims = wp.vec3i(*(int(d) for d in dims))
        self.inv_cell = float(np.float32(1.0) / np.float32(self.cell))
        self.cell_count = wp.zeros(int(dims.prod()), dtype=wp.int32)
        self.cell_items = wp.full((int(dims.prod()), CELL_CAPACITY), -1, dtype=wp.int32)
        self.set_micro(micro)
        self._record_launches()
        # graphs of m steps (by m); None: the launches run directly
        use = s.use_graphs
        if use is None:
            use = is_cuda and wp.is_conditional_graph_supported()
        self.graphs: dict[int, Any] | None = {} if use else None

    # ------------------------------------------------------------------ setup

    @contextlib.contextmanager
    def _stream_scope(self) -> Iterator[None]:
        """This solver's stream as the device's current one, under ``_DEVICE_LOCK`` (on CPU
        the lock alone)."""
        t0 = time.perf_counter()
        with _DEVICE_LOCK:
            self.waits["lock"] += time.perf_counter() - t0
            _free_released()
            if self.stream is None:
                yield
                return
            with wp.ScopedStream(self.stream, sync_enter=False):
                yield

    def __del__(self) -> None:
        """Hand the device objects to the next solver call, which frees them under
        ``_DEVICE_LOCK`` (``_RELEASED``): the garbage collector may run in any thread, even in
        one that is capturing a graph."""
        if getattr(self, "stream", None) is not None and _RELEASED is not None:  # not CPU
            _RELEASED.append(vars(self).copy())

    def _fetch(self, *arrays: wp.array) -> list[np.ndarray]:
        """Host copies of device arrays. On CUDA they are copied on this solver's stream into
        pinned buffers, and the wait for them holds no lock: other solvers' threads go on
        launching meanwhile (``numpy()`` would copy on the CUDA default stream, which waits for
        every stream of the device)."""
        hosts = []
        with self._stream_scope():
            if self.stream is None:  # CPU: the arrays are host memory already
                return [a.numpy() for a in arrays]
            for a in arrays:
                entry = self._pinned.get(id(a))
                if entry is None or entry[0] is not a:
                    host = wp.empty(a.shape, dtype=a.dtype, device="cpu", pinned=True)
                    entry = self._pinned[id(a)] = (a, host)
                wp.copy(entry[1], a, stream=self.stream)
                hosts.append(entry[1])
        t0 = time.perf_counter()
        with _CAPTURE_GATE.waiting():
            wp.synchronize_stream(self.stream)
        self.waits["stream"] += time.perf_counter() - t0
        return [h.numpy().copy() for h in hosts]

    def _slots(self, cap: int, n: int, dtype: Any, value: Any = 0) -> wp.array:
        """A (cap, n) per-contact array: contiguous on CUDA, a transposed (n, cap) on CPU."""
        if wp.get_device(self.device).is_cuda:
            return wp.full((cap, n), value, dtype=dtype)
        return wp.full((n, cap), value, dtype=dtype).transpose()

    def _alloc_bodies(self) -> None:
        nb = max(1, self.nb)
        domain = 10.0
        kind = np.zeros(nb, np.int32)
        pos = np.zeros((nb, 3))
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (nb, 1))
        dims = np.zeros((nb, 3))
        vel = np.zeros((nb, 3))
        om = np.zeros((nb, 3))
        mu = np.full(nb, -1.0)
        mur = np.full(nb, -1.0)
        adh = np.zeros(nb)
        axis = np.tile([0.0, 0.0, 1.0], (nb, 1))
        load = np.zeros(nb)
        mass = np.zeros(nb)
        damp = np.zeros(nb)
        rb = np.zeros(nb)
        for i, bd in enumerate(self.bodies):
            kind[i] = BODY_KINDS[bd.kind]
            pos[i] = bd.position
            quat[i] = _quat_normalised(bd.rotation)
            dims[i] = bd.size
            vel[i] = bd.velocity
            om[i] = bd.angular_velocity
            mu[i] = -1.0 if bd.mu is None else bd.mu
            mur[i] = -1.0 if bd.mu_r is None else bd.mu_r
            adh[i] = 1.0 if bd.adhesive else 0.0
            ax = np.asarray(bd.load_axis, dtype=np.float64)
            axis[i] = ax / np.linalg.norm(ax)
            load[i] = bd.load
            mass[i] = bd.mass
            damp[i] = bd.damping
            rb[i] = bd.bounding_radius(domain)
        self.body_kind = wp.array(kind, dtype=wp.int32)
        self.body_x = wp.array(pos, dtype=wp.vec3)
        self.body_q = wp.array(quat, dtype=wp.quat)
        self.body_dims = wp.array(dims, dtype=wp.vec3)
        self.body_v_set = wp.array(vel, dtype=wp.vec3)
        self.body_vel = wp.array(vel, dtype=wp.vec3)
        self.body_omega = wp.array(om, dtype=wp.vec3)
        self.body_mu = wp.array(mu, dtype=float)
        self.body_mu_r = wp.array(mur, dtype=float)
        self.body_adhesion = wp.array(adh, dtype=float)
        self.body_axis = wp.array(axis, dtype=wp.vec3)
        self.body_load = wp.array(load, dtype=float)
        self.body_mass = wp.array(mass, dtype=float)
        self.body_damping = wp.array(damp, dtype=float)
        self.body_v_axis = wp.zeros(nb, dtype=float)
        # accumulator rows: spread the wall-contact atomics on a GPU, one row on a CPU
        rows = 64 if wp.get_device(self.device).is_cuda else 1
        self.body_force = wp.zeros((rows, nb), dtype=wp.vec3)
        self.body_torque = wp.zeros((rows, nb), dtype=wp.vec3)
        self.body_force_sum = wp.zeros(nb, dtype=wp.vec3)
        self.body_torque_sum = wp.zeros(nb, dtype=wp.vec3)
        self.body_rbound = wp.array(rb, dtype=float)
        self.body_disp = wp.zeros(nb, dtype=float)
        self._sum_substeps = 0
        # set_body_states: one staged upload
        self._reactions = np.zeros((self.nb, 6))  # summed force, torque (read with the status)
        self._body_stage = wp.zeros((nb, 14), dtype=float)
        self._stage_host = np.zeros((nb, 14), dtype=np.float32)

    def _record_launches(self) -> None:
        """Pre-pack the launches (replayed without argument packing)."""
        dev = self.device
        n_cells = self.cell_count.shape[0]
        self._launch_clear_cells = wp.launch(
            clear_cells, dim=n_cells, inputs=[self.cell_count], device=dev, record_cmd=True
        )
        self._launch_bin = wp.launch(
            bin_particles,
            dim=self.n,
            inputs=[
                self.x,
                self.inv_cell,
                self.cell_dims,
                self.cell_count,
                self.cell_items,
                self.flags,
            ],
            device=dev,
            record_cmd=True,
        )
        self._launch_sort_cells = wp.launch(
            sort_cells,
            dim=n_cells,
            inputs=[self.cell_count, self.cell_items],
            device=dev,
            record_cmd=True,
        )
        self._launch_build = wp.launch(
            build_neighbours,
            dim=self.n,
            inputs=[
                self.cell_count,
                self.cell_items,
                self.inv_cell,
                self.cell_dims,
                self.n,
                self.nb,
                self.x,
                self.r,
                self.r_max,
                self.skin,
                self.body_kind,
                self.body_x,
                self.body_q,
                self.body_dims,
                self.body_adhesion,
                self.half,
                self.nbr,
                self.count,
                self.ht,
                self.hr,
                self._nbr_new,
                self._count_new,
                self._ht_new,
                self._hr_new,
                self.x_ref,
                self.flags,
            ],
            device=dev,
            record_cmd=True,
        )
        self._launch_adopt = wp.launch(
            adopt_neighbours,
            dim=self.n,
            inputs=[
                self._nbr_new,
                self._count_new,
                self._ht_new,
                self._hr_new,
                self.nbr,
                self.count,
                self.ht,
                self.hr,
            ],
            device=dev,
            record_cmd=True,
        )
        self._launch_finish = wp.launch(
            finish_rebuild,
            dim=1,
            inputs=[self._need, self.body_disp, self.nb, self._rebuilds],
            device=dev,
            record_cmd=True,
        )
        self._launch_contact, self._launch_contact_eval = (
            wp.launch(
                contact_forces_slots if self.slot_threads else contact_forces,
                dim=self.n * self.capacity if self.slot_threads else self.n,
                inputs=[
                    self.n,
                    self.x,
                    self.v,
                    self.w,
                    self.r,
                    self.inv_inertia,
                    self.mat,
                    self.nbr,
                    self.count,
                    self.ht,
                    self.hr,
                    self.body_kind,
                    self.body_x,
                    self.body_q,
                    self.body_dims,
                    self.body_vel,
                    self.body_omega,
                    self.body_mu,
                    self.body_mu_r,
                    self.body_adhesion,
                    dt,
                    self.half,
                    self.f,
                    self.t,
                    self.body_force,
                    self.body_torque,
                ],
                device=dev,
                record_cmd=True,
            )
            for dt in (self.dt, 0.0)
        )
        self._launch_integrate = wp.launch(
            integrate_particles,
            dim=self.n,
            inputs=[
                self.x,
                self.v,
                self.w,
                self.f,
                self.t,
                self.inv_mass,
                self.inv_inertia,
                wp.vec3(*self.settings.gravity),
                self.dt,
            ],
            device=dev,
            record_cmd=True,
        )
        self._launch_bodies = wp.launch(
            update_bodies,
            dim=max(1, self.nb),
            inputs=[
                self.body_kind,
                self.body_x,
                self.body_q,
                self.body_v_set,
                self.body_omega,
                self.body_axis,
                self.body_load,
                self.body_mass,
                self.body_damping,
                self.body_v_axis,
                self.body_vel,
                self.body_force,
                self.body_torque,
                self.body_force_sum,
                self.body_torque_sum,
                self.body_rbound,
                self.body_disp,
                self.dt,
            ],
            device=dev,
            record_cmd=True,
        )
        self._launch_guard = wp.launch(
            guard_state,
            dim=self.n,
            inputs=[
                self.x,
                self.v,
                self.w,
                self.x_ref,
                self.mass,
                self.inv_inertia,
                float(self.settings.max_speed),
                float(self.max_disp),
                float(self.settings.rebuild_fraction * self.max_disp),
                float(self.substeps * self.dt),
                self.flags,
                self.values,
                self.energy,
            ],
            device=dev,
            record_cmd=True,
        )
        self._launch_schedule = [
            wp.launch(
                schedule_rebuild,
                dim=1,
                inputs=[
                    self.flags,
                    self.values,
                    self.body_disp,
                    self.nb,
                    float(self.settings.rebuild_fraction * self.max_body_disp),
                    float(self.max_body_disp),
                    check_bodies,
                    self._need,
                ],
                device=dev,
                record_cmd=True,
            )
            for check_bodies in (0, 1)
        ]
        self._launch_gather = wp.launch(
            gather_status,
            dim=1,
            inputs=[
                self.flags,
                self.values,
                self.energy_sum,
                self._rebuilds,
                self.body_force_sum,
                self.body_torque_sum,
                self.nb,
            ],
            outputs=[self._status],
            device=dev,
            record_cmd=True,
        )

    def _rebuild(self) -> None:
        """Cell grid and Verlet list from the current positions; each history follows its pair
        into the new list. Kernels only, no allocation (it runs as a conditional branch of a
        graph, where CUDA allows no memory nodes)."""
        self._launch_clear_cells.launch()
        self._launch_bin.launch()
        self._launch_sort_cells.launch()
        self._launch_build.launch()
        self._launch_adopt.launch()
        self._launch_finish.launch()

    @_on_stream
    def request_rebuild(self) -> None:
        """Rebuild the neighbour list before the next step."""
        self._need.fill_(1)

    def _substeps(self) -> None:
        """``substeps`` x (contact forces, particle integration, body update)."""
        for _ in range(self.substeps):
            if self._accumulate:
                self.f.zero_()
                self.t.zero_()
            self._launch_contact.launch()
            self._launch_integrate.launch()
            if self.nb > 0:
                self._launch_bodies.launch()

    def _steps(self, m: int) -> None:
        """``m`` steps, each a rebuild if one is due, the substeps and the guard, with no
        read-back: one CUDA graph, or direct launches. The first scheduling also sees jumps
        that ``set_body_states`` made since the last step."""
        self._launch_schedule[0].launch()
        for _ in range(m):
            wp.capture_if(self._need, on_true=self._rebuild)
            self._substeps()
            self._launch_guard.launch()
            self._launch_schedule[1].launch()

    @_on_stream
    def _run_steps(self, m: int) -> None:
        """``m`` steps: their graph (captured at its first use) or direct launches. A graph
        that fails to capture, or to instantiate at its first launch (where CUDA checks what a
        conditional node holds), warns, and the steps run as direct launches from then on.
        Nothing runs during a capture, nor in a launch that fails to instantiate."""
        if self.graphs is None:
            self._steps(m)
            return
        graph = self.graphs.get(m)
        fresh = graph is None
        try:
            if fresh:
                with _CAPTURE_GATE.capturing(), wp.ScopedCapture(device=self.device) as cap:
                    self._steps(m)
                graph = cap.graph
            wp.capture_launch(graph)
        except RuntimeError as err:
            if not fresh:
                raise
            warnings.warn(
                f"DEM solver: graph capture failed on {self.device} ({err}); "
                "stepping with direct launches",
                RuntimeWarning,
                stacklevel=3,
            )
            self.graphs = None
            self._steps(m)
            return
        self.graphs[m] = graph

    # ------------------------------------------------------------------ parameters and bodies

    @_on_stream
    def set_micro(self, micro: MicroParams) -> None:
        """Change the contact parameters (between steps; the time step stays as it was, and a
        change of mu_r restarts the rolling springs)."""
        if not isinstance(micro, MicroParams):
            raise TypeError("micro must be a MicroParams")
        dt_crit = critical_time_step(micro, float(self.masses.min()))
        if hasattr(self, "dt") and self.dt > dt_crit:
            raise ValueError(
                f"time step {self.dt:.3e} s exceeds the stable limit {dt_crit:.3e} s of the new "
                "micro-parameters"
            )
        m = Material()
        m.kn, m.ks, m.bn, m.bs = micro.kn, micro.ks, micro.bn, micro.bs
        m.mu, m.mu_r, m.adhesion = micro.mu, micro.mu_r, micro.cohesion
        m.adhesion_range = ADHESION_RANGE
        m.rolling_damping = ROLLING_DAMPING_RATIO
        wp.copy(self.mat, wp.array([m], dtype=Material, device=self.device))
        if hasattr(self, "hr") and micro.mu_r != self.micro.mu_r:
            # rolling springs are not tracked while mu_r = 0: start them afresh
            self.hr.zero_()
            self._hr_new.zero_()
        self.micro = micro

    @_on_stream
    def set_time_step(self, dt: float) -> None:
        """Change the time step (s) between steps: the launches are recorded anew with it and
        captured graphs dropped. Raises ValueError above the stable limit of the current
        micro-parameters (``critical_time_step``)."""
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"time step must be positive, got {dt}")
        dt_crit = critical_time_step(self.micro, float(self.masses.min()))
        if dt > dt_crit:
            raise ValueError(f"time step {dt:.3e} s exceeds the stable limit {dt_crit:.3e} s")
        self.dt = dt
        self._record_launches()
        if self.graphs is not None:
            self.graphs = {}

    def _body_index(self, body: int | str) -> int:
        if isinstance(body, str):
            for i, bd in enumerate(self.bodies):
                if bd.name == body:
                    return i
            raise KeyError(f"no body named {body!r}")
        if not 0 <= body < self.nb:
            raise IndexError(f"body index {body} out of range (0..{self.nb - 1})")
        return int(body)

    @_on_stream
    def _set_row(self, arr: wp.array, idx: int, value: Any) -> None:
        host = arr.numpy()
        host[idx] = value
        arr.assign(host)

    @_on_stream
    def set_body_velocity(
        self,
        body: int | str,
        velocity: Sequence[float] | None = None,
        angular_velocity: Sequence[float] | None = None,
    ) -> None:
        """Prescribe a body's linear (m/s) and/or angular (rad/s) velocity."""
        b = self._body_index(body)
        if velocity is not None:
            self._set_row(self.body_v_set, b, np.asarray(velocity, np.float32))
            self._set_row(self.body_vel, b, np.asarray(velocity, np.float32))
        if angular_velocity is not None:
            self._set_row(self.body_omega, b, np.asarray(angular_velocity, np.float32))

    @_on_stream
    def set_body_load(self, body: int | str, load: float, reset_velocity: bool = False) -> None:
        """Set the applied force (N) along a load-controlled body's axis."""
        b = self._body_index(body)
        self._set_row(self.body_load, b, float(load))
        if reset_velocity:
            self._set_row(self.body_v_axis, b, 0.0)

    @_on_stream
    def set_body_dynamics(self, body: int | str, mass: float, damping: float = 0.0) -> None:
        """Make a body load-controlled along its axis (mass > 0, kg; dashpot N s/m) or purely
        prescribed (mass = 0)."""
        if mass < 0.0 or damping < 0.0:
            raise ValueError("body mass and damping must be non-negative")
        b = self._body_index(body)
        self.bodies[b].mass, self.bodies[b].damping = float(mass), float(damping)
        self._set_row(self.body_mass, b, float(mass))
        self._set_row(self.body_damping, b, float(damping))

    @_on_stream
    def set_body_pose(
        self,
        body: int | str,
        position: Sequence[float] | None = None,
        size: Sequence[float] | None = None,
        rotation: Sequence[float] | None = None,
    ) -> None:
        """Move or resize a body between steps (the neighbour list is rebuilt before the next
        step)."""
        b = self._body_index(body)
        if position is not None:
            self._set_row(self.body_x, b, np.asarray(position, np.float32))
        if size is not None:
            self._set_row(self.body_dims, b, np.asarray(size, np.float32))
            bd = self.bodies[b]
            bd.size = tuple(float(s) for s in size)
            self._set_row(self.body_rbound, b, bd.bounding_radius(10.0))
        if rotation is not None:
            self._set_row(self.body_q, b, _quat_normalised(rotation).astype(np.float32))
        self.request_rebuild()

    @_on_stream
    def set_body_states(
        self,
        bodies: Sequence[int],
        position: np.ndarray,
        rotation: np.ndarray,
        velocity: np.ndarray,
        angular_velocity: np.ndarray,
    ) -> None:
        """Prescribe pose (quaternions x, y, z, w) and twist of several bodies at once, between
        steps, without a neighbour rebuild: the jump from each body's integrated pose is added
        to its skin budget on the device, so a large jump schedules a rebuild before the next
        step. One upload and one launch, no read-back."""
        idx = np.asarray(bodies, dtype=np.int64)
        k = len(idx)
        st = self._stage_host  # the launch reads its first k rows only
        st[:k, 0] = idx
        st[:k, 1:4] = np.asarray(position, np.float64).reshape(k, 3)
        st[:k, 4:8] = np.asarray(rotation, np.float64).reshape(k, 4)
        st[:k, 8:11] = np.asarray(velocity, np.float64).reshape(k, 3)
        st[:k, 11:14] = np.asarray(angular_velocity, np.float64).reshape(k, 3)
        self._body_stage.assign(st)
        wp.launch(
            apply_body_states,
            dim=k,
            inputs=[
                self._body_stage,
                self.body_x,
                self.body_q,
                self.body_v_set,
                self.body_vel,
                self.body_omega,
                self.body_disp,
            ],
            device=self.device,
        )

    @_on_stream
    def relocate_particles(
        self,
        positions: np.ndarray,
        moved: np.ndarray | None = None,
        radii: np.ndarray | None = None,
    ) -> None:
        """Replace all particle positions (between steps). The particles flagged in ``moved``
        (boolean, or indices) are re-seeded: velocities and spins set to zero and every contact
        history that involves them cleared. ``radii`` (all particles) may give re-seeded grains
        new sizes (masses follow; none below the current smallest radius, so the time step stays
        stable). The neighbour list is rebuilt before the next step."""
        x = np.asarray(positions, dtype=np.float64)
        if x.shape != (self.n, 3) or not np.isfinite(x).all():
            raise ValueError(f"positions must be a finite ({self.n}, 3) array, got {x.shape}")
        if radii is not None:
            r = np.asarray(radii, dtype=np.float64)
            if r.shape != (self.n,) or r.min() < self.radii.min() or r.max() > self.r_max:
                raise ValueError("new radii must lie within the current radius range")
            self.radii = r.copy()
            self.masses = particle_masses(r, self.density)
            self.total_mass = float(self.masses.sum())
            self.r.assign(r.astype(np.float32))
            self.mass.assign(self.masses.astype(np.float32))
            self.inv_mass.assign((1.0 / self.masses).astype(np.float32))
            self.inv_inertia.assign((1.0 / (0.4 * self.masses * r**2)).astype(np.float32))
        self.x.assign(x.astype(np.float32))
        if moved is not None:
            mask = np.zeros(self.n, dtype=bool)
            mask[np.asarray(moved)] = True
            if mask.any():
                v, w = self.velocities(), self.angular_velocities()
                v[mask] = 0.0
                w[mask] = 0.0
                self.set_velocities(v, w)
                nbr = self.nbr.numpy()
                ids = np.where(mask)[0]
                clear = np.isin(nbr, ids) | mask[None, :]
                for hist in (self.ht, self.hr):
                    h = hist.numpy().copy()
                    h[clear] = 0.0
                    hist.assign(h)
        self.request_rebuild()

    @_on_stream
    def body_positions(self) -> np.ndarray:
        return self.body_x.numpy()[: self.nb].astype(np.float64)

    @_on_stream
    def body_velocities(self) -> np.ndarray:
        return self.body_vel.numpy()[: self.nb].astype(np.float64)

    @_on_stream
    def reset_body_forces(self) -> None:
        self.body_force_sum.zero_()
        self.body_torque_sum.zero_()
        self._sum_substeps = 0
        self._reactions = np.zeros((self.nb, 6))

    def body_forces(self, reset: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Mean contact force (N) and torque (N m, about each body's position) on each body over
        the substeps since the last reset."""
        k = max(1, self._sum_substeps)
        # the sums as of the last guard read-back, which ended the last step
        f = self._reactions[:, :3] / k
        t = self._reactions[:, 3:] / k
        if reset:
            self.reset_body_forces()
        return f, t

    # ------------------------------------------------------------------ stepping

    def step(self, n_steps: int = 1, check_interval: int | None = None) -> None:
        """Advance ``n_steps`` x ``substeps`` time steps, reading the guard back every
        ``check_interval`` steps (None: the settings') and at the end (``check``)."""
        n = int(n_steps)
        every = self.settings.check_interval if check_interval is None else int(check_interval)
        if every < 1:
            raise ValueError(f"check_interval must be >= 1, got {check_interval}")
        while n > 0:
            m = min(n, every)
            self._run_steps(m)
            self.n_steps += m
            self.time += m * self.substeps * self.dt
            if self.nb > 0:
                self._sum_substeps += m * self.substeps
            n -= m
            self.check(m)

    def advance(self, duration: float) -> int:
        """Advance at least ``duration`` seconds; returns the number of steps taken."""
        n = max(1, math.ceil(duration / (self.substeps * self.dt) - 1e-9))
        self.step(n)
        return n

    @property
    def n_rebuilds(self) -> int:
        """Neighbour rebuilds so far, as of the last guard read-back."""
        return self._n_rebuilds

    def check(self, steps: int = 1) -> None:
        """Read the guard back: raise SimulationUnstable (naming the cause) or
        NeighbourCapacityError for anything flagged over the last ``steps`` steps."""
        with self._stream_scope():
            wp.utils.array_sum(self.energy, out=self.energy_sum)
            self._launch_gather.launch()
        status = self._fetch(self._status)[0].astype(np.float64)  # the check's one read-back
        flags = status[:_ST_VALUES].astype(np.int64)
        values = status[_ST_VALUES:_ST_ENERGY]
        ke = float(status[_ST_ENERGY])
        self._n_rebuilds = int(status[_ST_REBUILDS])
        self._reactions = status[_ST_BODIES:].reshape(self.nb, 6)
        t = f"t = {self.time:.6f} s (step {self.n_steps})"
        if steps > 1:
            t = f"the {steps} steps up to {t}"
        if flags[_FLAG_NONFINITE] > 0:
            raise SimulationUnstable(
                "non-finite", f"{flags[_FLAG_NONFINITE]} particles have NaN/inf state at {t}"
            )
        if flags[_FLAG_CELL_OVERFLOW] > 0:
            raise NeighbourCapacityError(
                f"{flags[_FLAG_CELL_OVERFLOW]} particles found their grid cell's "
                f"{CELL_CAPACITY} slots full at {t}: grains packed far denser than a granular "
                "bed, or many outside the initial extent (they share buckets)"
            )
        if flags[_FLAG_OVERFLOW] > 0:
            raise NeighbourCapacityError(
                f"{flags[_FLAG_OVERFLOW]} particles exceed {self.capacity} "
                "neighbour slots; raise SolverSettings.neighbour_capacity or reduce the skin"
            )
        if flags[_FLAG_SPEED] > 0:
            raise SimulationUnstable(
                "speed",
                f"{flags[_FLAG_SPEED]} particles exceed {self.settings.max_speed} m/s "
                f"(max {values[_VAL_SPEED]:.3g} m/s) at {t}; {self._fastest()}",
            )
        if not math.isfinite(ke) or ke > self.max_ke:
            raise SimulationUnstable(
                "kinetic energy", f"kinetic energy {ke:.4g} J exceeds {self.max_ke:.4g} J at {t}"
            )
        if flags[_FLAG_SKIN] > 0:
            raise SimulationUnstable(
                "skin",
                f"{flags[_FLAG_SKIN]} particles moved {values[_VAL_DISP]:.3g} m > "
                f"{self.max_disp:.3g} m since the last neighbour rebuild at {t}; "
                f"{self._farthest()}; lower substeps or raise the skin",
            )
        if flags[_FLAG_BODY_SKIN] > 0:
            raise SimulationUnstable(
                "skin",
                f"a body moved {values[_VAL_BODY_DISP]:.3g} m > {self.max_body_disp:.3g} m "
                f"since the last neighbour rebuild at {t}",
            )
        self.last_kinetic_energy = ke

    def _grain(self, i: int, x: np.ndarray) -> str:
        """Grain ``i``, its radius and where it is (``x``: the positions read back)."""
        where = ", ".join(f"{c:.4g}" for c in x[i])
        return f"grain {i} (r = {self.radii[i]:.3g} m), at ({where}) m"

    @_on_stream
    def _fastest(self) -> str:
        """Where the fastest grain is (read back only when a check fails)."""
        v = self.velocities()
        i = int(np.argmax((v * v).sum(1)))
        return f"the fastest, {self._grain(i, self.positions())}"

    @_on_stream
    def _farthest(self) -> str:
        """Which grain moved farthest since the last neighbour rebuild, and how fast it goes
        (read back only when the skin check fails): a grain thrown fast, or a blow-up."""
        x = self.positions()
        i = int(np.argmax(np.linalg.norm(x - self.x_ref.numpy(), axis=1)))
        speed = float(np.linalg.norm(self.velocities()[i]))
        return f"the farthest, {self._grain(i, x)}, moving at {speed:.3g} m/s"

    @_on_stream
    def contact_forces(self) -> ContactForces:
        """Contact forces and torques on every particle and body in the current state (no time
        advance, histories unchanged). Rebuilds the neighbour list."""
        self._rebuild()
        if self._accumulate:
            self.f.zero_()
            self.t.zero_()
        self.body_force.zero_()
        self.body_torque.zero_()
        self._launch_contact_eval.launch()
        out = ContactForces(
            self.f.numpy().astype(np.float64),
            self.t.numpy().astype(np.float64),
            self.body_force.numpy().astype(np.float64).sum(0)[: self.nb],
            self.body_torque.numpy().astype(np.float64).sum(0)[: self.nb],
        )
        self.body_force.zero_()
        self.body_torque.zero_()
        return out

    # ------------------------------------------------------------------ state access

    def positions(self) -> np.ndarray:
        return self._fetch(self.x)[0].astype(np.float64)

    def velocities(self) -> np.ndarray:
        return self._fetch(self.v)[0].astype(np.float64)

    def angular_velocities(self) -> np.ndarray:
        return self._fetch(self.w)[0].astype(np.float64)

    @_on_stream
    def set_velocities(self, v: np.ndarray, w: np.ndarray | None = None) -> None:
        self.v.assign(np.asarray(v, dtype=np.float32))
        if w is not None:
            self.w.assign(np.asarray(w, dtype=np.float32))

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy, J."""
        v = self.velocities()
        w = self.angular_velocities()
        inertia = 0.4 * self.masses * self.radii**2
        return float(
            0.5 * (self.masses * (v * v).sum(1)).sum() + 0.5 * (inertia * (w * w).sum(1)).sum()
        )

    @_on_stream
    def contact_counts(self) -> np.ndarray:
        """Neighbour-list entries per particle (contacts plus skin candidates; pairs once in
        half mode)."""
        return self.count.numpy().copy()

    def bytes_per_particle(self) -> float:
        """Device memory of the per-particle and neighbour arrays, divided by n."""
        arrays = [self.x, self.v, self.w, self.f, self.t, self.x_ref, self.r, self.mass]
        arrays += [self.inv_mass, self.inv_inertia, self.energy]
        arrays += [self.nbr, self.count, self.ht, self.hr]
        arrays += [self._nbr_new, self._count_new, self._ht_new, self._hr_new]
        arrays += [self.cell_count, self.cell_items]
        total = sum(a.size * wp.types.type_size_in_bytes(a.dtype) for a in arrays)
        return total / self.n

    def _state_arrays(self) -> dict[str, wp.array]:
        d = {
            "x": self.x,
            "v": self.v,
            "w": self.w,
            "x_ref": self.x_ref,
            "mat": self.mat,
            "body_x": self.body_x,
            "body_q": self.body_q,
            "body_dims": self.body_dims,
            "body_v_set": self.body_v_set,
            "body_vel": self.body_vel,
            "body_omega": self.body_omega,
            "body_load": self.body_load,
            "body_v_axis": self.body_v_axis,
            "body_rbound": self.body_rbound,
            "nbr": self.nbr,
            "count": self.count,
            "ht": self.ht,
            "hr": self.hr,
        }
        return d

    @_on_stream
    def snapshot(self) -> Snapshot:
        """Copy the full state (restorable with ``restore``)."""
        arrays = {k: wp.clone(a) for k, a in self._state_arrays().items()}
        return Snapshot(
            arrays=arrays,
            time=self.time,
            n_steps=self.n_steps,
            micro=self.micro,
            body_sizes=[tuple(float(v) for v in b.size) for b in self.bodies],
        )

    @_on_stream
    def restore(self, snap: Snapshot) -> None:
        """Restore a snapshot in place (array pointers, hence CUDA graphs, stay valid)."""
        for k, a in self._state_arrays().items():
            wp.copy(a, snap.arrays[k])
        self.time, self.n_steps = snap.time, snap.n_steps
        self.request_rebuild()
        if snap.micro is not None:
            self.micro = snap.micro
        for bd, size in zip(self.bodies, snap.body_sizes, strict=True):
            bd.size = size
        self.reset_body_forces()
        self.flags.zero_()
        self.values.zero_()
