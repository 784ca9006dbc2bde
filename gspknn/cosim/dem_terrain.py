"""The Warp DEM soil as a co-simulation terrain: a moving particle patch under each wheel.

Each wheel rolls on its own bed of spheres (the calibrated micro-parameters of the terrain's
(c, phi), ``gspknn.calibration``): a box of length ``patch_length`` along the driving direction,
``tyre width + 2 margin`` wide and ``depth`` deep, with a rough floor and frictionless walls. The
wheel is a rigid cylinder body of the DEM solver whose pose and twist are prescribed from the
vehicle at every exchange step; the force and torque the particles exert on it, averaged over
the DEM substeps of the exchange step, are returned to the vehicle (explicit co-simulation with
a one-step lag, as in Chrono's terrain nodes). All patches live in one ``DemSolver``, side
by side in the solver's frame.

Moving patch (after Chrono's granular terrain): each patch works in its own local frame, world
= local + T_k, so float32 positions stay small however far the vehicle drives. When a wheel's
centre comes within ``lead`` of its patch front, the patch moves forward by ``shift``: the local
frame is translated (every particle's local x decreases by ``shift``) and the particles pushed
behind the rear wall (the rut the wheel has left) are re-seeded, at rest and with cleared
contact histories, into the vacated front slab, at the positions of a fresh settled slab cut
from the initial bed, filled from the bottom (template grains that would overlap the grains
staying at the front are left out; grains beyond the template's count are dropped above the
front). Particles thrown out of the box are also dropped above the front of their patch. The
patch and particle counts never change; re-seeded grains take the sizes of the fresh slab's
grains, so the mass changes only by the size sampling.

Symmetry (``symmetric``, the default): the vehicle is symmetric about its xz plane and drives
straight on homogeneous soil, so the expected wrenches on a left and a right wheel are mirror
images; only the left wheels (wheel 2k of each pair 2k, 2k + 1) roll on particle patches and
wheel 2k + 1 gets the mirror image of wheel 2k's wrench (F_y, M_x and M_z change sign). Without
it, grain noise gives the wheels unequal forces, and a vehicle with no steering (no driver to
hold the line) yaws and drifts off its patches within metres; the symmetry also halves the
particle count.

Tread (``lugs`` > 0): the tyre is a cylinder of the carcass radius (radius - lug_height) with
``lugs`` box bars of ``lug_height`` x ``lug_thickness`` across its width, evenly spaced, that
turn with the wheel (prescribed bodies too; their reactions are summed onto the wheel, torques
about its centre). Spheres on a smooth rigid cylinder roll under it and carry little shear, so
a smooth tyre gets far less traction than the Wong-Reece model of the same (c, phi); bars that
trap grains between them shear the soil itself, as a tyre's tread and Chrono's meshed tyres do.

The bed is generated on a jittered lattice, settled under gravity normal to the bed with a low
preparation friction and no cohesion (as the shear samples), its surface moved to z = 0, and the
terrain's micro-parameters switched on with gravity rotated by the slope; a short relaxation
lets the cohesive bonds form before the vehicle arrives.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from gspknn.cosim.terrains import (
    DugIn,
    RolledBack,
    WheelGeometry,
    WheelKinematics,
    WheelWrench,
    _frames,
    kinematic_slip,
)

_G = 9.81
_SCAN_INTERVAL = 5e-3  # s between two scans for grains thrown out of their patch


@dataclass(frozen=True)
class DemTerrainSettings:
    """Fidelity of the DEM terrain (JSON-friendly; ``cosim.dem`` in the config)."""

    radius: float = 0.02  # m, mean grain radius (Chrono's granular terrain node)
    radius_spread: float = 0.2  # radii uniform in r (1 +- spread)
    density: float = 2500.0  # kg/m^3
    patch_length: float = 1.6  # m along the driving direction
    # m between the tyre's side and the patch's side wall. A frictionless wall is a mirror: at
    # 0.1 m it stood for a twin wheel 0.2 m beside the tyre and held the displaced grains in
    # the rut. Towed wheel (20 bars, 20 % slip) on a Table I-like set: DP/W -0.09, -0.04,
    # +0.02, -0.01 at 0.1, 0.25, 0.4, 0.6 m; the HMMWV from 3 m/s on level c = 12.3 kPa,
    # phi = 44.3 deg: 2.2 m/s, slip 0.66 after 6 s at 0.1 m, 4.7 m/s, slip 0.39 at 0.4 m
    # (docs/dem_soil.md, "Side walls"; 2026-12-17)
    margin: float = 0.4
    depth: float = 0.24  # m, settled bed depth
    shift: float = 0.3  # m, patch move
    lead: float = 0.6  # m, shift once the wheel centre is this close to the patch front
    behind: float = 0.5  # m, the wheel centre's initial distance from the patch's rear wall
    wheel_friction: float = 0.8  # tyre-grain sliding friction
    # tyre-grain rolling resistance; None: the soil's own mu_r (module docstring)
    wheel_rolling_friction: float | None = None
    wheel_adhesive: bool = False  # the soil's cohesion also acts between tyre and grains
    # tread (module docstring): bars across the tyre, evenly spaced around it; 0: a smooth tyre
    lugs: int = 0
    lug_height: float = 0.02  # m, radial; the tyre's carcass radius is the radius minus this
    lug_thickness: float = 0.02  # m, along the circumference
    settle_time: float = 1.0  # s, cap of the gravity deposition
    relax_time: float = 0.05  # s with the terrain's parameters before the vehicle arrives
    skin: float = 0.6  # Verlet skin, fraction of the mean radius
    max_speed: float = 60.0  # m/s, grains thrown faster stop the run (blow-up guard)
    max_wheel_speed: float = 25.0  # m/s, sets the DEM steps per exchange step (skin budget)
    dt_fraction: float = 0.5  # DEM step as a fraction of the critical step
    # vehicle-terrain exchange step, s: the grain bed under a wheel is far stiffer than the
    # Bekker-Wong soil, and explicit coupling at the Bekker step (3 ms) makes a loaded wheel
    # chatter on it; 0.25 ms settles a 100 kg wheel under 2 kN without bouncing
    exchange_dt: float = 2.5e-4
    # continue the Bekker-Wong launch: the vehicle comes onto the grains at the steady state of
    # the same (c, phi, slope) on Bekker-Wong soil (speed, gear, lock-up, engine speed) and
    # drives on until the steady state on DEM soil (``gspknn.cosim.run.simulate_vmax``)
    warm_start: bool = True
    # m/s, the most the warm start may carry onto the grains: above it the vehicle starts at
    # this speed in the shift logic's gear and accelerates to its DEM steady state from below,
    # as the paper's accelerating vehicle does, instead of being braked down to it from the
    # Bekker-Wong speed (the grains' inertial drag at speed made that approach dig in); None:
    # the Bekker-Wong state, uncapped
    warm_start_cap: float | None = 3.0
    # left-right symmetry: patches under the left wheels only (FL, RL), the right wheels get the
    # mirror images of their wrenches (module docstring)
    symmetric: bool = True
    device: str = "auto"  # Warp device

    def __post_init__(self) -> None:
        names = ("radius", "density", "patch_length", "depth", "shift", "lead", "behind")
        for name in (*names, "exchange_dt"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"cosim.dem.{name} must be positive, got {getattr(self, name)}")
        if self.margin < 0.0 or self.wheel_friction < 0.0:
            raise ValueError("cosim.dem.margin and cosim.dem.wheel_friction must be >= 0")
        if self.wheel_rolling_friction is not None and self.wheel_rolling_friction < 0.0:
            raise ValueError("cosim.dem.wheel_rolling_friction must be >= 0")
        if self.lead + self.behind + self.shift > self.patch_length:
            raise ValueError(
                "cosim.dem: lead + behind + shift must not exceed patch_length "
                f"({self.lead} + {self.behind} + {self.shift} > {self.patch_length})"
            )
        if self.lugs < 0 or (self.lugs and not (self.lug_height > 0 and self.lug_thickness > 0)):
            raise ValueError("cosim.dem: lugs must be >= 0, with positive lug_height/thickness")
        if self.warm_start_cap is not None and not self.warm_start_cap > 0.0:
            raise ValueError(
                f"cosim.dem.warm_start_cap must be positive or null, got {self.warm_start_cap}"
            )
        if self.depth < 4.0 * self.radius:
            raise ValueError("cosim.dem.depth must be at least two grain diameters")

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> DemTerrainSettings:
        d = dict(d or {})
        bad = set(d) - {f.name for f in fields(cls)}
        if bad:
            raise TypeError(f"unknown cosim.dem settings: {sorted(bad)}")
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def wheel_clearance(
    x: np.ndarray, r: np.ndarray, centre: tuple[float, float], geometry: WheelGeometry
) -> float:
    """Lowest height of the centre of a wheel (a cylinder, axis along y, over (x, y) = centre)
    that no sphere of the bed (centres x, radii r) overlaps; -inf if none is under it.

    A sphere at a lateral distance e = |y - y_c| - w/2 beyond the tyre's side reaches the rim
    edge only within r_e = sqrt(r^2 - e^2); under the tread r_e = r. It is clear of the wheel
    once the axis is sqrt((R + r_e)^2 - dx^2) above it.
    """
    R, hw = geometry.radius, 0.5 * geometry.width
    e = np.maximum(np.abs(x[:, 1] - centre[1]) - hw, 0.0)
    r_e = np.sqrt(np.maximum(r * r - e * e, 0.0))
    reach = (R + r_e) ** 2 - (x[:, 0] - centre[0]) ** 2
    under = (e < r) & (reach > 0.0)
    if not under.any():
        return -math.inf
    return float((x[under, 2] + np.sqrt(reach[under])).max())


def _quat_from_matrix(rot: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices -> (n, 4) unit quaternions (x, y, z, w), w >= 0.

    Shepperd's method: of 4 w^2 = 1 + tr R and 4 x_i^2 = 1 + 2 R_ii - tr R, the largest gives
    a well-conditioned component, the off-diagonal sums and differences the other three. Scalar
    code for the few wheels of an exchange step, where it is faster than scipy's Rotation or
    vectorised numpy.
    """
    m = np.asarray(rot, dtype=np.float64).reshape(-1, 3, 3)
    out = np.empty((len(m), 4))
    for k, r in enumerate(m.tolist()):
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r
        tr = r00 + r11 + r22
        if tr >= max(r00, r11, r22):
            s = 2.0 * math.sqrt(1.0 + tr)
            q = ((r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s, 0.25 * s)
        elif r00 >= r11 and r00 >= r22:
            s = 2.0 * math.sqrt(1.0 + 2.0 * r00 - tr)
            q = (0.25 * s, (r01 + r10) / s, (r02 + r20) / s, (r21 - r12) / s)
        elif r11 >= r22:
            s = 2.0 * math.sqrt(1.0 + 2.0 * r11 - tr)
            q = ((r01 + r10) / s, 0.25 * s, (r12 + r21) / s, (r02 - r20) / s)
        else:
            s = 2.0 * math.sqrt(1.0 + 2.0 * r22 - tr)
            q = ((r02 + r20) / s, (r12 + r21) / s, 0.25 * s, (r10 - r01) / s)
        sign = -1.0 if q[3] < 0.0 else 1.0
        norm = sign / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        out[k] = (q[0] * norm, q[1] * norm, q[2] * norm, q[3] * norm)
    return out


@dataclass
class _Patch:
    offset: np.ndarray  # T_k: world = solver + offset (x and y; z = 0)
    y0: float  # solver-frame y of the patch's side wall y0
    idx: np.ndarray  # particle indices of this patch
    shifts: int = 0


@dataclass
class DemTerrainStats:
    """Counters of a DEM terrain run."""

    particles: int = 0
    dem_steps: int = 0
    rebuilds: int = 0
    shifts: int = 0
    reseeded: int = 0
    escaped: int = 0
    dt_dem: float = float("nan")
    settle_wall_s: float = 0.0  # the bed's deposition and the solver's build and relaxation
    extra: dict[str, Any] = field(default_factory=dict)


class DemTerrain:
    """Warp DEM soil with a moving patch under each wheel (module docstring).

    Args:
        geometry: tyre radius and width.
        micro: the terrain's DEM micro-parameters (``gspknn.dem.MicroParams``).
        slope_deg: terrain inclination; gravity is rotated by it (+x uphill).
        settings: fidelity (``DemTerrainSettings``).
        dt: the co-simulation's exchange step, s (a whole number of DEM steps).
        n_wheels: wheels (patches: one per wheel, or per left wheel when symmetric).
        seed: seed of the particle generation.
    """

    def __init__(
        self,
        geometry: WheelGeometry,
        micro: Any,
        slope_deg: float,
        settings: DemTerrainSettings | None = None,
        dt: float = 3e-3,
        n_wheels: int = 4,
        seed: int = 0,
    ):
        from gspknn.dem import MicroParams

        if not isinstance(micro, MicroParams):
            raise TypeError("micro must be a gspknn.dem.MicroParams")
        if not 0.0 <= slope_deg < 90.0:
            raise ValueError(f"slope must lie in [0, 90) deg, got {slope_deg}")
        if not dt > 0.0:
            raise ValueError(f"exchange step must be positive, got {dt}")
        self.geometry = geometry
        self.micro = micro
        self.slope_deg = float(slope_deg)
        self.settings = settings or DemTerrainSettings()
        self.dt_exchange = float(dt)
        self.n_wheels = int(n_wheels)
        if self.settings.symmetric and self.n_wheels % 2:
            raise ValueError("a symmetric DEM terrain needs wheels in left-right pairs")
        # the wheels on patches; with symmetry wheel 2k + 1 mirrors wheel 2k
        step_w = 2 if self.settings.symmetric else 1
        self._on_patch = np.arange(0, self.n_wheels, step_w)
        self.seed = int(seed)
        self.width = geometry.width + 2.0 * self.settings.margin
        self.solver: Any = None
        self.patches: list[_Patch] = []
        self.stats = DemTerrainStats()
        self._kin: WheelKinematics | None = None
        self._force: np.ndarray | None = None  # mean grain force on each wheel, last step
        self._torque: np.ndarray | None = None
        self._template: np.ndarray | None = None
        self._bed_cache: tuple[np.ndarray, np.ndarray, float] | None = None
        self.bed_depth = math.nan  # m, the settled bed's depth, once built (the floor's z is -it)
        self._rng = np.random.default_rng([self.seed, 41])
        self._exchanges = 0
        self._scan_every = max(1, round(_SCAN_INTERVAL / self.dt_exchange))

    @property
    def failure_types(self) -> tuple[type[Exception], ...]:
        """Errors that end a co-simulation as ``failed`` (a blow-up, a wheel off its patch)."""
        from gspknn.dem.solver import DemError

        return (DemError,)

    # ------------------------------------------------------------------ the Terrain contract

    def rest_height(self, load: float) -> float:
        """The wheel starts touching the settled bed and sinks under its load in the first
        instants of the run: its centre is at the radius above the surface (z = 0, the bed's
        mean height), or higher where a grain under the tyre stands out of the surface
        (``wheel_clearance``). A wheel set down into a grain would throw it out of the bed at
        tens of m/s at the first step."""
        x, r, _ = self._settled_bed()
        st = self.settings
        centre = (st.behind, 0.5 * self.width)
        return max(self.geometry.radius, wheel_clearance(x, r, centre, self.geometry))

    def contact(self, wheels: WheelKinematics) -> WheelWrench:
        """The mean particle force and torque on each wheel over the last exchange step (at
        the first call: the contact force of the initial state)."""
        if self.solver is None:
            self._build(wheels)
        self._kin = wheels
        if self._force is None:
            cf = self.solver.contact_forces()
            self._set_wrenches(*self._wheel_wrenches(cf.body_force, cf.body_torque))
        f = _frames(wheels)
        sinkage = np.maximum(0.0, self.geometry.radius - wheels.position[:, 2])
        slip = kinematic_slip(f.spin, self.geometry.radius, f.vx, 0.05)
        return WheelWrench(
            self._force.copy(), self._torque.copy(), self._force[:, 2].copy(), sinkage, slip
        )

    def step(self, dt: float) -> None:
        """Advance the particles over one exchange step with the wheels moving with the twist
        last passed to ``contact``, then shift the patches that need it."""
        if self._kin is None:
            raise RuntimeError("DemTerrain.step before contact")
        if abs(dt - self.dt_exchange) > 1e-9 * self.dt_exchange:
            raise ValueError(f"exchange step {dt} differs from the terrain's {self.dt_exchange}")
        s = self.solver
        w = self._kin
        s.set_body_states(*self._wheel_body_states(w))
        s.reset_body_forces()
        s.step(self._steps_per_exchange)
        f, t = s.body_forces(reset=False)  # reset before the next exchange step's steps
        self._set_wrenches(*self._wheel_wrenches(f, t))
        self.stats.dem_steps += self._steps_per_exchange * s.substeps
        self.stats.rebuilds = s.n_rebuilds
        self._maintain(w)

    # ------------------------------------------------------------------ internals

    def _lug_frames(self, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lug centres relative to their wheel centres, (n_on, lugs, 3), and lug quaternions,
        (n_on, lugs, 4), for the wheels' rotation matrices (n_on, 3, 3)."""
        from scipy.spatial.transform import Rotation

        st = self.settings
        n_on, n = len(rotation), st.lugs
        th = 2.0 * math.pi * np.arange(n) / n
        rc = self.geometry.radius - 0.5 * st.lug_height
        local = np.stack([rc * np.sin(th), np.zeros(n), rc * np.cos(th)], axis=1)
        lever = np.einsum("wij,kj->wki", rotation, local)
        rw = Rotation.from_matrix(np.repeat(rotation, n, axis=0))
        rk = Rotation.from_rotvec(np.tile(np.stack([0 * th, th, 0 * th], axis=1), (n_on, 1)))
        return lever, (rw * rk).as_quat().reshape(n_on, n, 4)

    def _wheel_body_states(self, w: WheelKinematics) -> tuple[np.ndarray, ...]:
        """Body ids, solver-frame positions, quaternions, velocities and angular velocities of
        the wheels on patches (and their lugs) for ``set_body_states``."""
        on = self._on_patch
        pos = w.position[on] - self._offsets()
        quat = _quat_from_matrix(w.rotation[on])
        vel, om = w.velocity[on], w.angular_velocity[on]
        if not self.settings.lugs:
            return self._wheel_ids, pos, quat, vel, om
        lever, lq = self._lug_frames(w.rotation[on])
        self._lever = lever
        n = self.settings.lugs
        lpos = (pos[:, None, :] + lever).reshape(-1, 3)
        lvel = (vel[:, None, :] + np.cross(om[:, None, :], lever)).reshape(-1, 3)
        lom = np.repeat(om, n, axis=0)
        ids = np.concatenate([self._wheel_ids, self._lug_ids.reshape(-1)])
        return (
            ids,
            np.concatenate([pos, lpos]),
            np.concatenate([quat, lq.reshape(-1, 4)]),
            np.concatenate([vel, lvel]),
            np.concatenate([om, lom]),
        )

    def _wheel_wrenches(self, f: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Force and torque (about the wheel centre) on each wheel on a patch, lugs included
        (levers of the pose set for the step)."""
        force, torque = f[self._wheel_ids].copy(), t[self._wheel_ids].copy()
        if self.settings.lugs:
            fl, tl = f[self._lug_ids], t[self._lug_ids]
            force += fl.sum(axis=1)
            torque += (tl + np.cross(self._lever, fl)).sum(axis=1)
        return force, torque

    def _set_wrenches(self, force: np.ndarray, torque: np.ndarray) -> None:
        """Wrenches of all wheels from those of the wheels on patches (mirrored if symmetric:
        reflection y -> -y, F -> (F_x, -F_y, F_z), M (a pseudo-vector) -> (-M_x, M_y, -M_z))."""
        if not self.settings.symmetric:
            self._force, self._torque = force, torque
            return
        f = np.repeat(force, 2, axis=0)
        t = np.repeat(torque, 2, axis=0)
        f[1::2, 1] *= -1.0
        t[1::2, 0] *= -1.0
        t[1::2, 2] *= -1.0
        self._force, self._torque = f, t

    def _offsets(self) -> np.ndarray:
        return np.array([p.offset for p in self.patches])

    def _settled_bed(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The settled bed of every patch (``_bed``), settled once."""
        if self._bed_cache is None:
            t0 = time.perf_counter()
            self._bed_cache = self._bed()
            self.stats.settle_wall_s += time.perf_counter() - t0
        return self._bed_cache

    def _bed(self) -> tuple[np.ndarray, np.ndarray, float]:
        """One settled bed in the local frame x in [0, L], y in [0, W], surface at z = 0, and
        its depth (the floor at z = -depth)."""
        from gspknn.dem import DemSolver, ParticleSpec, SolverSettings
        from gspknn.dem.packing import bed_height, deposit, lattice_particles, open_box

        st = self.settings
        spec = ParticleSpec(st.radius, st.radius_spread, st.density)
        v_mean = 4.0 / 3.0 * math.pi * st.radius**3 * (1.0 + st.radius_spread**2)
        n = max(1, round(st.patch_length * self.width * st.depth * 0.6 / v_mean))
        x, r = lattice_particles(
            (0.0, 0.0, 0.0), (st.patch_length, self.width, np.inf), spec, n, self._rng
        )
        top = float((x[:, 2] + r).max())
        prep = self.micro.replace(mu=0.1, mu_r=0.0, cohesion=0.0)
        settings = SolverSettings(substeps=10, skin=st.skin, dt_fraction=st.dt_fraction)
        box = open_box(st.patch_length, self.width, top, 0.05, mu=0.0)
        box[0].mu = None  # rough floor
        s = DemSolver(x, r, st.density, prep, box, settings, st.device)
        deposit(s, top, st.settle_time, rms_speed_tol=0.01)
        x = s.positions()
        h = bed_height(x, r)
        x[:, 2] -= h
        return x, r, h

    def _build(self, wheels: WheelKinematics) -> None:
        from gspknn.dem import Body, DemSolver, SolverSettings
        from gspknn.dem.packing import open_box
        from gspknn.dem.solver import ADHESION_RANGE, critical_time_step, particle_masses

        x_bed, r_bed, depth = self._settled_bed()  # counts its own time (rest_height may ask)
        t0 = time.perf_counter()
        st = self.settings
        L, W = st.patch_length, self.width
        self.bed_depth = depth
        gap = 0.5  # m between patches in the solver's frame
        xs, rs, bodies, patches = [], [], [], []
        wall_h = 0.5 * self.geometry.radius + 0.3
        for k, wk in enumerate(self._on_patch):
            y0 = k * (W + gap)
            xs.append(x_bed + np.array([0.0, y0, 0.0]))
            rs.append(r_bed)
            for b in open_box(L, W, depth + wall_h, 0.05, mu=0.0):
                b.position = (b.position[0], b.position[1] + y0, b.position[2] - depth)
                b.name = f"{b.name}_{k}"
                if b.name.startswith("bottom"):
                    b.mu = None
                bodies.append(b)
            centre = wheels.position[wk]
            offset = np.array([centre[0] - st.behind, centre[1] - (y0 + 0.5 * W), 0.0])
            n0 = sum(len(a) for a in xs[:-1])
            patches.append(_Patch(offset, y0, np.arange(n0, n0 + len(x_bed))))
        n_on = len(self._on_patch)
        self._wheel_ids = np.arange(len(bodies), len(bodies) + n_on)
        tyre = {
            "mu": st.wheel_friction,
            "mu_r": st.wheel_rolling_friction,
            "adhesive": st.wheel_adhesive,
        }
        carcass = self.geometry.radius - (st.lug_height if st.lugs else 0.0)
        for k, wk in enumerate(self._on_patch):
            bodies.append(
                Body(
                    "cylinder",
                    wheels.position[wk] - patches[k].offset,
                    (carcass, 0.5 * self.geometry.width, 0.0),
                    name=f"wheel_{k}",
                    **tyre,
                )
            )
        self._lug_ids = np.arange(len(bodies), len(bodies) + n_on * st.lugs).reshape(n_on, -1)
        self._lever = np.zeros((n_on, st.lugs, 3))
        if st.lugs:
            lever, lq = self._lug_frames(wheels.rotation[self._on_patch])
            half = (0.5 * st.lug_thickness, 0.5 * self.geometry.width, 0.5 * st.lug_height)
            for k, wk in enumerate(self._on_patch):
                for j in range(st.lugs):
                    bodies.append(
                        Body(
                            "box",
                            wheels.position[wk] - patches[k].offset + lever[k, j],
                            half,
                            rotation=tuple(lq[k, j]),
                            name=f"lug_{k}_{j}",
                            **tyre,
                        )
                    )
        x = np.concatenate(xs)
        r = np.concatenate(rs)
        th = math.radians(self.slope_deg)
        # DEM step: a whole number of steps per exchange step, few enough substeps per solver
        # step (between two guard runs) that a wheel at max_wheel_speed and a grain at the
        # guard's max_speed stay inside their skin budgets: a grain flung by the rim can then
        # never outrun its neighbour list unnoticed (it would trip the speed guard first)
        m_min = float(particle_masses(r, st.density).min())
        dt_max = st.dt_fraction * critical_time_step(self.micro, m_min)
        skin = st.skin * float(r.mean())
        gap_pp = ADHESION_RANGE * 0.5 * float(r.max())
        max_disp = 0.5 * (skin - gap_pp)  # a grain's budget (DemSolver.max_disp)
        max_body = skin - ADHESION_RANGE * float(r.max()) - max_disp
        # a lug's surface moves at up to the speed plus the rim speed, and its bounding sphere
        # turns with the wheel
        body_speed = st.max_wheel_speed
        if st.lugs:
            rb = float(np.linalg.norm([st.lug_thickness, self.geometry.width, st.lug_height]))
            body_speed *= 2.0 + 0.5 * rb / self.geometry.radius
        t_check = min(0.4 * max_body / body_speed, 0.4 * max_disp / st.max_speed)
        k_steps = max(1, math.ceil(self.dt_exchange / t_check))
        sub = max(1, math.ceil(self.dt_exchange / (dt_max * k_steps)))
        dt_dem = self.dt_exchange / (k_steps * sub)
        settings = SolverSettings(
            dt=dt_dem,
            substeps=sub,
            check_interval=k_steps,  # one read-back per exchange step
            skin=st.skin,
            gravity=(-_G * math.sin(th), 0.0, -_G * math.cos(th)),
            max_speed=st.max_speed,
        )
        self.solver = DemSolver(x, r, st.density, self.micro, bodies, settings, st.device)
        self._steps_per_exchange = k_steps
        self.patches = patches
        # the fresh slab that re-seeds a patch front: the bed's front slab, as settled
        front = x_bed[:, 0] >= L - st.shift
        self._template = x_bed[front] - np.array([L - st.shift, 0.0, 0.0])
        self._template_r = r_bed[front]
        # let the terrain's own parameters (cohesion) act before the vehicle arrives, wheels
        # parked above the surface
        zero = np.zeros_like(wheels.velocity)
        parked = WheelKinematics(
            wheels.position + np.array([0.0, 0.0, 0.5]), wheels.rotation, zero, zero
        )
        self.solver.set_body_states(*self._wheel_body_states(parked))
        self.solver.advance(st.relax_time)
        self.stats.particles = self.solver.n
        self.stats.dt_dem = dt_dem
        self.stats.settle_wall_s += time.perf_counter() - t0
        self.stats.extra["build_waits"] = dict(self.solver.waits)  # the stepping's are the rest

    def _maintain(self, w: WheelKinematics) -> None:
        """Re-seed escaped grains (a scan every ``_SCAN_INTERVAL`` s of simulated time, or
        with a shift) and shift the patches whose wheel nears the front. Particle positions are
        read from the device only then. A wheel behind its patch's rear wall raises
        ``RolledBack``, a tyre below its bed's floor ``DugIn``."""
        st = self.settings
        L, W = st.patch_length, self.width
        self._exchanges += 1
        self._check_sideways(w)
        wheel_xs = w.position[self._on_patch, 0] - self._offsets()[:, 0]  # in the patch frames
        if (wheel_xs < 0.0).any():  # a patch only moves forward: behind it there is no soil
            k = int(np.argmin(wheel_xs))
            raise RolledBack(
                f"wheel {self._on_patch[k]} slid back off the rear of its soil patch"
                f" ({-wheel_xs[k]:.2f} m behind it) on the {self.slope_deg:g} deg slope"
            )
        # the floor holds the grains, not the tyre: a wheel that has dug the grains out from
        # under it sinks through the floor unopposed (metres within a second) and squeezes the
        # grains left between the floor and its tread (a blow-up at the finer grains). No steady
        # run has come within 40 mm of it (docs/cosimulation.md, "The validation terrains with
        # the centre differential locked")
        bottom = w.position[self._on_patch, 2] - self.geometry.radius
        if (bottom < -self.bed_depth).any():
            k = int(np.argmin(bottom))
            raise DugIn(
                f"wheel {self._on_patch[k]} dug through the {self.bed_depth:.3f} m bed: its"
                f" tyre reaches {-bottom[k]:.3f} m below the surface on the"
                f" {self.slope_deg:g} deg slope"
            )
        shifting = bool((wheel_xs > L - st.lead).any())
        if not shifting and self._exchanges % self._scan_every:
            return
        s = self.solver
        x = s.positions()
        r = s.radii.copy()
        moved: list[np.ndarray] = []
        changed = False
        for k, p in enumerate(self.patches):
            xl = x[p.idx]
            local_y = xl[:, 1] - p.y0
            out = (
                (xl[:, 0] < -0.05)
                | (xl[:, 0] > L + 0.05)
                | (local_y < -0.05)
                | (local_y > W + 0.05)
                | (xl[:, 2] < -self.bed_depth - 0.05)
                | (xl[:, 2] > 2.0)
            )
            if out.any():
                ids = p.idx[out]
                x[ids] = self._drop_positions(x, p, len(ids))
                moved.append(ids)
                self.stats.escaped += len(ids)
                changed = True
            wheel_x = wheel_xs[k]
            while wheel_x > L - st.lead:
                ids = self._shift(x, p, r)
                moved.append(ids)
                wheel_x -= st.shift
                changed = True
        if changed:
            s.relocate_particles(x, np.concatenate(moved), r)

    def _check_sideways(self, w: WheelKinematics) -> None:
        st = self.settings
        for k, p in enumerate(self.patches):
            wk = self._on_patch[k]
            if abs(w.position[wk, 1] - p.offset[1] - (p.y0 + 0.5 * self.width)) > st.margin:
                from gspknn.dem.solver import DemError

                raise DemError(f"wheel {wk} left its soil patch sideways (margin {st.margin} m)")

    def _drop_positions(self, x: np.ndarray, p: _Patch, n: int) -> np.ndarray:
        """Positions above the front slab of patch p, stacked clear of the surface."""
        st = self.settings
        top = float(x[p.idx, 2].max()) + 3.0 * st.radius
        d = 2.3 * st.radius * (1.0 + st.radius_spread)
        per_row = max(1, int(self.width / d) - 1)
        k = np.arange(n)
        xs = st.patch_length - 0.5 * st.shift + (k // per_row % 3 - 1) * d
        ys = p.y0 + 0.5 * d + (k % per_row) * d + 0.25 * d
        zs = top + (k // (3 * per_row)) * d
        return np.stack([xs, ys, zs], axis=1)

    def _shift(self, x: np.ndarray, p: _Patch, r: np.ndarray) -> np.ndarray:
        """Move patch p forward by ``shift`` (module docstring); returns the re-seeded ids."""
        from scipy.spatial import cKDTree

        st = self.settings
        L = st.patch_length
        xl = x[p.idx]
        xl[:, 0] -= st.shift
        tmpl = self._template + np.array([L - st.shift, p.y0, 0.0])
        # drop template grains that would overlap the grains staying at the front
        near = xl[:, 0] > L - st.shift - 3.0 * st.radius * (1.0 + st.radius_spread)
        keep = np.ones(len(tmpl), dtype=bool)
        if near.any():
            pts, rad_near = xl[near], r[p.idx][near]
            tree = cKDTree(pts)
            cand = tree.query_ball_point(tmpl, self._template_r + float(rad_near.max()))
            for i, (c, ri, js) in enumerate(zip(tmpl, self._template_r, cand, strict=True)):
                if js and np.any(np.linalg.norm(pts[js] - c, axis=1) < ri + rad_near[js]):
                    keep[i] = False
        tmpl, tmpl_r = tmpl[keep], self._template_r[keep]
        # grains left behind the rear wall are re-seeded: into the template's slots from the
        # bottom up; any beyond the template's count are dropped above the front
        behind = np.where(xl[:, 0] - r[p.idx] < 0.0)[0]
        order = np.argsort(tmpl[:, 2], kind="stable")
        k = min(len(behind), len(tmpl))
        mv = behind[:k]
        xl[mv] = tmpl[order[:k]]
        x[p.idx] = xl
        r[p.idx[mv]] = tmpl_r[order[:k]]  # fresh grains take the slab's sizes
        extra = p.idx[behind[k:]]
        if len(extra):
            x[extra] = self._drop_positions(x, p, len(extra))
        mv = np.concatenate([p.idx[mv], extra])
        p.offset = p.offset + np.array([st.shift, 0.0, 0.0])
        p.shifts += 1
        self.stats.shifts += 1
        self.stats.reseeded += len(mv)
        return mv
