"""HMMWV multibody model built in Pinocchio: free-flyer chassis, four prismatic suspension
joints with spring-damper forces, four revolute wheel joints.

Default data are Project Chrono's HMMWV (projectchrono/chrono, src/chrono_models/vehicle/hmmwv/):
chassis from HMMWV_Chassis.cpp, axle positions from HMMWV_VehicleFull.cpp, track, unsprung
parts and springs from HMMWV_DoubleWishbone(Reduced).cpp, wheel and rigid tyre from
HMMWV_Wheel.cpp and HMMWV_RigidTire.cpp. The double wishbone is reduced to a vertical
prismatic joint at the wheel centre carrying the spindle, upright and both arms, with Chrono's
linear spring and damper rates applied at the wheel (motion ratio 1, assumed) and the springs'
free length set so that the vehicle rests at design ride height on level ground.

Frames: the chassis frame has x forward, y left, z up, its origin midway between the axles at
wheel-centre height; the wheel joints spin about their local y axis (forward rolling is
positive spin). Corner order is FL, FR, RL, RR.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
import pinocchio as pin

from gspknn.vehicle.powertrain import PowertrainParams, _tuplify, centre_clutch_torque

G0 = 9.81  # m/s^2

CORNERS = ("FL", "FR", "RL", "RR")


@dataclass(frozen=True)
class HMMWVParams:
    """Vehicle parameters; every value is Chrono's HMMWV unless marked as assumed."""

    chassis_mass: float = 2086.52  # kg, HMMWV_Chassis.cpp
    chassis_inertia: tuple[float, float, float] = (1078.52, 2955.66, 3570.20)  # about COM
    chassis_com: tuple[float, float, float] = (0.056, 0.0, 0.213)  # m, chassis frame
    axle_x: tuple[float, float] = (1.688965, -1.688965)  # front, rear; HMMWV_VehicleFull.cpp
    half_track: float = 35.815 * 0.0254  # spindle y = 35.815 in; HMMWV_DoubleWishbone.cpp
    # spindle 14.705 + upright 19.45 + upper arm 5.813 + lower arm 23.965 kg per corner
    carrier_mass: float = 14.705 + 19.45 + 5.813 + 23.965
    # HMMWV_RigidTire (37.6 kg; 3.84, 6.69, 3.84) + HMMWV_Wheel (18.8 kg; 0.4634, 0.6243, 0.4634)
    wheel_mass: float = 37.6 + 18.8
    wheel_inertia: tuple[float, float, float] = (3.84 + 0.4634, 6.69 + 0.6243, 3.84 + 0.4634)
    tire_radius: float = 0.467  # m, HMMWV_RigidTire.cpp
    tire_width: float = 0.254  # m
    spring_rate: tuple[float, float] = (167.1e3, 369.2e3)  # N/m front, rear
    damping: tuple[float, float] = (22.46e3, 35.0e3)  # N s/m front, rear
    travel: float = 0.12  # m, bump-stop clearance either way (assumed)
    bump_stop_factor: float = 10.0  # bump-stop rate / spring rate (assumed)
    # Aerodynamics (assumed: no Chrono or published drag data). Cd mid-range of 0.6-0.7 for a
    # boxy vehicle; A = 3.6 m^2, 91 % of the 2.16 m x 1.83 m M998 envelope (3.95 m^2).
    drag_coefficient: float = 0.65
    frontal_area: float = 3.6  # m^2
    air_density: float = 1.2  # kg/m^3
    powertrain: PowertrainParams = field(default_factory=PowertrainParams)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HMMWVParams:
        """Build from a JSON-like dict (nested ``powertrain`` dict allowed)."""
        names = {f.name for f in fields(cls)}
        bad = set(d) - names
        if bad:
            raise TypeError(f"unknown vehicle parameters: {sorted(bad)}")
        conv = {k: _tuplify(v) for k, v in d.items() if k != "powertrain"}
        if "powertrain" in d:
            conv["powertrain"] = PowertrainParams.from_dict(d["powertrain"])
        return replace(cls(), **conv)

    @property
    def unsprung_mass(self) -> float:
        return self.carrier_mass + self.wheel_mass

    @property
    def total_mass(self) -> float:
        return self.chassis_mass + 4.0 * self.unsprung_mass

    def corner_positions(self) -> np.ndarray:
        """Wheel-centre positions in the chassis frame at design ride height, (4, 3)."""
        xf, xr = self.axle_x
        w = self.half_track
        return np.array([[xf, w, 0.0], [xf, -w, 0.0], [xr, w, 0.0], [xr, -w, 0.0]])

    def corner_rates(self) -> tuple[np.ndarray, np.ndarray]:
        """Spring rate and damping per corner (FL, FR, RL, RR)."""
        k = np.repeat(np.asarray(self.spring_rate, float), 2)
        c = np.repeat(np.asarray(self.damping, float), 2)
        return k, c

    def spring_preload(self) -> np.ndarray:
        """Spring force at design ride height = static sprung load per corner on level ground.

        Lever rule on the chassis COM: front share = (x_com - x_r) / (x_f - x_r). This fixes
        the springs' free length; on a slope the same springs deflect differently.
        """
        xf, xr = self.axle_x
        front = (self.chassis_com[0] - xr) / (xf - xr)
        w = self.chassis_mass * G0 / 2.0
        return np.array([front * w, front * w, (1 - front) * w, (1 - front) * w])

    def static_wheel_loads(self) -> np.ndarray:
        """Normal load per wheel on level ground (N): spring preload + unsprung weight."""
        return self.spring_preload() + self.unsprung_mass * G0


@dataclass
class VehicleModel:
    """The Pinocchio model with the joint bookkeeping the co-simulation needs."""

    params: HMMWVParams
    model: pin.Model
    chassis: int
    suspension: tuple[int, ...]
    wheels: tuple[int, ...]
    iv_susp: np.ndarray
    iq_susp: np.ndarray
    iv_wheel: np.ndarray
    iq_wheel: np.ndarray
    spring_rate: np.ndarray
    damping: np.ndarray
    preload: np.ndarray
    corners: np.ndarray  # (4, 3) suspension joint placements in the chassis frame

    @property
    def mass(self) -> float:
        return float(sum(self.model.inertias[i].mass for i in range(1, self.model.njoints)))

    def set_gravity(self, slope_deg: float, g: float = G0) -> None:
        """Gravity for a vehicle driving up a slope of ``slope_deg`` along +x of the terrain frame:
        g = -g (sin theta, 0, cos theta)."""
        th = np.radians(slope_deg)
        self.model.gravity.linear = np.array([-g * np.sin(th), 0.0, -g * np.cos(th)])

    def set_wheel_armature(self, inertia: float) -> None:
        """Rotor inertia added on each wheel spin DOF (reflected driveline inertia)."""
        arm = np.zeros(self.model.nv)
        arm[self.iv_wheel] = inertia
        self.model.armature = arm


def build_model(p: HMMWVParams | None = None) -> VehicleModel:
    """Build the 14-DOF Pinocchio model: free flyer (6) + 4 prismatic PZ + 4 revolute RY."""
    p = p or HMMWVParams()
    model = pin.Model()
    model.name = "hmmwv"
    chassis = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "chassis")
    model.appendBodyToJoint(
        chassis,
        pin.Inertia(p.chassis_mass, np.asarray(p.chassis_com), np.diag(p.chassis_inertia)),
        pin.SE3.Identity(),
    )
    susp, wheels = [], []
    # carrier inertia (assumed): a 0.3 m solid sphere of the carrier mass, it only needs to be > 0
    i_carrier = np.eye(3) * 0.4 * p.carrier_mass * 0.15**2
    for name, pos in zip(CORNERS, p.corner_positions(), strict=True):
        s = model.addJoint(chassis, pin.JointModelPZ(), pin.SE3(np.eye(3), pos), f"susp_{name}")
        model.appendBodyToJoint(s, pin.Inertia(p.carrier_mass, np.zeros(3), i_carrier),
                                pin.SE3.Identity())  # fmt: skip
        w = model.addJoint(s, pin.JointModelRY(), pin.SE3.Identity(), f"wheel_{name}")
        model.appendBodyToJoint(
            w, pin.Inertia(p.wheel_mass, np.zeros(3), np.diag(p.wheel_inertia)), pin.SE3.Identity()
        )
        susp.append(s)
        wheels.append(w)
    k, c = p.corner_rates()
    vm = VehicleModel(
        params=p,
        model=model,
        chassis=chassis,
        suspension=tuple(susp),
        wheels=tuple(wheels),
        iv_susp=np.array([model.joints[j].idx_v for j in susp]),
        iq_susp=np.array([model.joints[j].idx_q for j in susp]),
        iv_wheel=np.array([model.joints[j].idx_v for j in wheels]),
        iq_wheel=np.array([model.joints[j].idx_q for j in wheels]),
        spring_rate=k,
        damping=c,
        preload=p.spring_preload(),
        corners=p.corner_positions(),
    )
    vm.set_gravity(0.0)
    return vm


def suspension_forces(q: np.ndarray, qd: np.ndarray, vm: VehicleModel) -> np.ndarray:
    """Generalised forces on the prismatic joints (q > 0: wheel up, spring compressed):

    tau = -(F0 + k q + c dq/dt) - k_b (|q| - travel)_+ sign(q),
    with F0 the static preload and k_b = bump_stop_factor * k a bump stop beyond the travel.
    """
    p = vm.params
    tau = -(vm.preload + vm.spring_rate * q + vm.damping * qd)
    over = np.abs(q) - p.travel
    hit = over > 0.0
    if np.any(hit):
        tau = tau - np.where(hit, p.bump_stop_factor * vm.spring_rate * over * np.sign(q), 0.0)
    return tau


def initial_configuration(vm: VehicleModel, wheel_heights: np.ndarray) -> np.ndarray:
    """Configuration with the chassis level and each wheel centre at ``wheel_heights`` (m above
    the terrain plane), the chassis at the mean height and the suspension taking the rest."""
    q = pin.neutral(vm.model)
    zc = float(np.mean(wheel_heights))
    q[2] = zc
    q[vm.iq_susp] = np.asarray(wheel_heights) - zc
    return q


def quat_to_matrix(qx: float, qy: float, qz: float, qw: float) -> np.ndarray:
    """Rotation matrix of a unit quaternion (Pinocchio's free-flyer order x, y, z, w)."""
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    return np.array(
        [
            [1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)],
            [2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)],
            [2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)],
        ]
    )


def wheel_states(
    vm: VehicleModel, q: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """World pose and twist of the four wheel frames, vectorised (equals Pinocchio's
    forwardKinematics oMi / v for the wheel joints, without per-joint Python calls).

    r_i = c_i + q_s,i e_z;  p_i = p + R r_i;  R_i = R R_y(q_w,i);
    v_i = R (v_0 + w_0 x r_i + dq_s,i e_z);  w_i = R (w_0 + dq_w,i e_y).
    Returns (position, rotation, velocity, angular velocity, chassis rotation).
    """
    rc = quat_to_matrix(*q[3:7].tolist())
    r = vm.corners.copy()
    r[:, 2] += q[vm.iq_susp]
    pos = r @ rc.T
    pos += q[:3]
    th = q[vm.iq_wheel]
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    # R R_y(t): columns c R e_x - s R e_z, R e_y, s R e_x + c R e_z
    rot = np.empty((len(th), 3, 3))
    rot[:, :, 0] = c * rc[:, 0] - s * rc[:, 2]
    rot[:, :, 1] = rc[:, 1]
    rot[:, :, 2] = s * rc[:, 0] + c * rc[:, 2]
    w0 = v[3:6]
    lin = np.empty_like(r)
    lin[:, 0] = v[0] + w0[1] * r[:, 2] - w0[2] * r[:, 1]
    lin[:, 1] = v[1] + w0[2] * r[:, 0] - w0[0] * r[:, 2]
    lin[:, 2] = v[2] + w0[0] * r[:, 1] - w0[1] * r[:, 0] + v[vm.iv_susp]
    ang = np.empty_like(r)
    ang[:] = w0
    ang[:, 1] += v[vm.iv_wheel]
    return pos, rot, lin @ rc.T, ang @ rc.T, rc


def step_dynamics(
    vm: VehicleModel,
    data: pin.Data,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    fext: pin.StdVec_Force,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One semi-implicit Euler step: a = ABA(q, v, tau, fext) (fext per joint, in the joint's
    local frame), v' = v + dt a, q' = q (+) v' dt (pin.integrate on the configuration space).
    Returns (q', v', a)."""
    a = pin.aba(vm.model, data, q, v, tau, fext)
    return (*_semi_implicit_euler(vm, q, v, a, dt), a)


def _semi_implicit_euler(
    vm: VehicleModel, q: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """v' = v + dt a, q' = q (+) v' dt: (q', v')."""
    v_new = v + dt * a
    return pin.integrate(vm.model, q, v_new * dt), v_new


def centre_coupling(vm: VehicleModel) -> np.ndarray:
    """The centre clutch's direction in the generalised coordinates, (nv,): c = (1, 1, -1, -1)
    / (2 b) on the wheel spins (FL, FR, RL, RR), 0 elsewhere (b: the bevel ratio, wheel speed /
    propshaft speed). c . v is the propshafts' relative speed w_f - w_r, each propshaft turning
    at its axle's mean wheel speed / b, and a clutch torque T on the front propshaft (-T on the
    rear) is the generalised force T c: each front wheel gains T / (2 b), each rear one loses it.
    """
    c = np.zeros(vm.model.nv)
    c[vm.iv_wheel] = np.array([1.0, 1.0, -1.0, -1.0]) / (2.0 * vm.params.powertrain.bevel_ratio)
    return c


def step_dynamics_clutched(
    vm: VehicleModel,
    data: pin.Data,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    fext: pin.StdVec_Force,
    dt: float,
    coupling: np.ndarray,
    limit: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """``step_dynamics`` with the centre differential's locking clutch (torque ``limit`` at the
    propshafts, N m; ``coupling`` from ``centre_coupling``).

    The accelerations are linear in the clutch torque T: a = a_0 + T M^-1 c, with a_0 from ABA
    without it and M^-1 c from a second ABA call with the unit torque added (the difference of
    the two, exact for the linear map). T is ``centre_clutch_torque`` of the relative speed
    c . v, relative acceleration c . a_0 and mobility c . M^-1 c (> 0: M is positive definite).
    Returns (q', v', a, T)."""
    a0 = pin.aba(vm.model, data, q, v, tau, fext).copy()
    da = pin.aba(vm.model, data, q, v, tau + coupling, fext) - a0
    t_c = centre_clutch_torque(
        float(coupling @ v), float(coupling @ a0), float(coupling @ da), limit, dt
    )
    a = a0 + t_c * da
    return (*_semi_implicit_euler(vm, q, v, a, dt), a, t_c)


def zero_forces(model: pin.Model) -> pin.StdVec_Force:
    """External-force vector (one zero pin.Force per joint) for ``pin.aba``."""
    fext = pin.StdVec_Force()
    for _ in range(model.njoints):
        fext.append(pin.Force.Zero())
    return fext
