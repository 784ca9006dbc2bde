"""Contact laws (small typed Warp functions) and the contact kernels.

Conventions for a contact of particle i with a partner j (a particle or a rigid body):
``n`` is the unit normal pointing from j to i, ``delta = r_i + r_j - |x_i - x_j|`` the overlap
(for a body, ``r_i`` minus the signed distance of the centre to the body surface), and ``v_rel``
the velocity of i relative to j at the contact point. Forces are the forces *on* i.

* normal:     F_n = kn delta - bn v_n                 (v_n = v_rel . n; no tension clamp, so the
              restitution is exactly e = exp(-pi zeta / sqrt(1 - zeta^2)), zeta = bn / 2 sqrt(m kn))
* adhesion:   F_a = -f_c for delta >= 0, -f_c (1 + delta / g) for -g < delta < 0, f_c = sigma_a pi
              R_eff^2, g = ADHESION_RANGE R_eff
* tangential: xi <- proj_t(xi) + v_t dt, F_t = -ks xi - bs v_t, |F_t| <= mu max(F_n, 0) + f_c
              (Mohr-Coulomb contact: the adhesive pressure also gives the overlapping contact a
              cohesive sliding strength f_c); when the cap is hit, xi = -(F_t + bs v_t) / ks
              (Cundall-Strack with history per contact)
* rolling:    theta <- proj_t(theta) + omega_t dt, M_r = -k_r theta - c_r omega_t with
              k_r = 2.25 kn mu_r^2 R_eff^2, c_r = 2 eta_r sqrt(I_r k_r),
              |M_r| <= mu_r R_eff max(F_n, 0) (elastic-plastic spring-dashpot, Ai et al.,
              Powder Technol. 2011; no dashpot while at the cap)

The neighbour list is a Verlet list with a skin: each particle owns ``capacity`` slots keyed by
the neighbour index (``j < n``: particle, ``j >= n``: body ``j - n``) that carry the tangential
and rolling history of that contact. A full list (both i->j and j->i; the CUDA default) lets
a thread write only its own particle's sums; a half list (j > i; the CPU default, where
launches run serially) computes each pair once and scatters the reaction to j. Reactions on
bodies are atomics in both modes. One contact is ``slot_contact``; ``contact_forces`` runs a
thread per particle over its slots (exact, ordered sums: the CPU default) and
``contact_forces_slots`` a thread per slot with atomic sums (the CUDA default, which fills a
GPU at a co-simulation's tens of thousands of grains; its sums, and so a run, vary in their
last bits from one run to the next).
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})

BODY_PLANE = wp.constant(0)
BODY_BOX = wp.constant(1)
BODY_CYLINDER = wp.constant(2)

ADHESION_RANGE = 0.05
"""Gap, as a fraction of R_eff, over which the adhesive pull fades to zero after separation."""
ROLLING_DAMPING_RATIO = 0.3
"""eta_r of the rolling dashpot, c_r = 2 eta_r sqrt(I_r k_r)."""
ROLLING_STIFFNESS_FACTOR = 2.25
"""k_r = 2.25 kn mu_r^2 R_eff^2 (Ai et al. 2011)."""


@wp.struct
class Material:
    """Contact parameters read by the kernels (a one-element device array, so that the values
    can change between phases without recapturing a CUDA graph)."""

    kn: float
    ks: float
    bn: float
    bs: float
    mu: float
    mu_r: float
    adhesion: float
    adhesion_range: float
    rolling_damping: float


# --------------------------------------------------------------------------- contact laws


@wp.func
def normal_force(delta: float, vn: float, kn: float, bn: float) -> float:
    """Linear spring-dashpot normal force on i along n: F_n = kn delta - bn v_n."""
    return kn * delta - bn * vn


@wp.func
def adhesion_pull(delta: float, f_c: float, gap: float) -> float:
    """Magnitude of the adhesive pull: f_c in contact, fading linearly to 0 over the gap."""
    pull = float(0.0)  # noqa: UP018 (a Warp dynamic variable, mutated below)
    if delta >= 0.0:
        pull = f_c
    elif delta > -gap:
        pull = f_c * (1.0 + delta / gap)
    return pull


@wp.func
def project_tangent(h: wp.vec3, n: wp.vec3) -> wp.vec3:
    """Project a history vector onto the plane normal to n (follows the contact's rotation;
    the length lost per step is of second order in the rotation angle)."""
    return h - n * wp.dot(n, h)


@wp.func
def tangential_force(
    xi: wp.vec3, vt: wp.vec3, n: wp.vec3, dt: float, ks: float, bs: float, f_cap: float
):
    """Cundall-Strack tangential force and updated spring displacement.

    xi' = proj_t(xi) + v_t dt, F_t = -ks xi' - bs v_t, capped at |F_t| <= f_cap; at the cap the
    spring is reset so that -ks xi' - bs v_t equals the capped force.
    """
    x = project_tangent(xi, n) + vt * dt
    ft = -ks * x - bs * vt
    fmag = wp.length(ft)
    if fmag > f_cap:
        if fmag > 0.0:
            ft = ft * (f_cap / fmag)
        x = -(ft + bs * vt) / ks
    return ft, x


@wp.func
def rolling_torque(
    theta: wp.vec3, w_rel: wp.vec3, n: wp.vec3, dt: float, kr: float, cr: float, m_cap: float
):
    """Elastic-plastic spring-dashpot rolling resistance and updated rolling angle.

    theta' = proj_t(theta) + omega_t dt, M = -kr theta' - cr omega_t while |kr theta'| <= m_cap,
    else M = -m_cap theta'/|theta'| (no dashpot) with theta' = -M / kr.
    """
    wt = w_rel - n * wp.dot(n, w_rel)
    th = project_tangent(theta, n) + wt * dt
    m = -kr * th
    mmag = wp.length(m)
    if mmag > m_cap:
        if mmag > 0.0:
            m = m * (m_cap / mmag)
        if kr > 0.0:
            th = -m / kr
        else:
            th = wp.vec3(0.0)
    else:
        m = m - cr * wt
    return m, th


@wp.func
def body_closest(kind: int, xb: wp.vec3, qb: wp.quat, dims: wp.vec3, p: wp.vec3):
    """Signed distance from p to the surface of a rigid body, outward unit normal, surface point.

    plane: half-space below the body's local z = 0 plane; box: half extents ``dims``;
    cylinder: axis along local y, radius ``dims[0]``, half width ``dims[1]``. The distance is
    negative when p lies inside the body.
    """
    pl = wp.quat_rotate_inv(qb, p - xb)
    nl = wp.vec3(0.0, 0.0, 1.0)
    cl = pl
    dist = float(0.0)  # noqa: UP018 (a Warp dynamic variable)
    if kind == BODY_PLANE:
        dist = pl[2]
        cl = wp.vec3(pl[0], pl[1], 0.0)
    elif kind == BODY_BOX:
        c = wp.vec3(
            wp.clamp(pl[0], -dims[0], dims[0]),
            wp.clamp(pl[1], -dims[1], dims[1]),
            wp.clamp(pl[2], -dims[2], dims[2]),
        )
        d = pl - c
        dl = wp.length(d)
        if dl > 0.0:
            dist = dl
            nl = d / dl
            cl = c
        else:
            # inside: leave through the nearest face
            sx = dims[0] - wp.abs(pl[0])
            sy = dims[1] - wp.abs(pl[1])
            sz = dims[2] - wp.abs(pl[2])
            if sx <= sy and sx <= sz:
                nl = wp.vec3(wp.sign(pl[0]), 0.0, 0.0)
                dist = -sx
                cl = wp.vec3(wp.sign(pl[0]) * dims[0], pl[1], pl[2])
            elif sy <= sz:
                nl = wp.vec3(0.0, wp.sign(pl[1]), 0.0)
                dist = -sy
                cl = wp.vec3(pl[0], wp.sign(pl[1]) * dims[1], pl[2])
            else:
                nl = wp.vec3(0.0, 0.0, wp.sign(pl[2]))
                dist = -sz
                cl = wp.vec3(pl[0], pl[1], wp.sign(pl[2]) * dims[2])
    else:
        radius = dims[0]
        hw = dims[1]
        rho = wp.vec3(pl[0], 0.0, pl[2])
        rl = wp.length(rho)
        e_r = wp.vec3(1.0, 0.0, 0.0)
        if rl > 0.0:
            e_r = rho / rl
        ay = wp.abs(pl[1])
        sy = wp.sign(pl[1])
        if ay <= hw and rl <= radius:
            if radius - rl < hw - ay:
                nl = e_r
                dist = rl - radius
                cl = wp.vec3(e_r[0] * radius, pl[1], e_r[2] * radius)
            else:
                nl = wp.vec3(0.0, sy, 0.0)
                dist = ay - hw
                cl = wp.vec3(pl[0], sy * hw, pl[2])
        elif ay <= hw:
            nl = e_r
            dist = rl - radius
            cl = wp.vec3(e_r[0] * radius, pl[1], e_r[2] * radius)
        elif rl <= radius:
            nl = wp.vec3(0.0, sy, 0.0)
            dist = ay - hw
            cl = wp.vec3(pl[0], sy * hw, pl[2])
        else:
            c = wp.vec3(e_r[0] * radius, sy * hw, e_r[2] * radius)
            d = pl - c
            dist = wp.length(d)
            nl = d / dist
            cl = c
    return dist, wp.quat_rotate(qb, nl), xb + wp.quat_rotate(qb, cl)


@wp.func
def contact_law(
    m: Material,
    delta: float,
    nrm: wp.vec3,
    v_rel: wp.vec3,
    w_rel: wp.vec3,
    r_eff: float,
    inv_inertia_sum: float,
    mu: float,
    mu_r: float,
    adhesion: float,
    h_t: wp.vec3,
    h_r: wp.vec3,
    dt: float,
):
    """Force on i, rolling couple on i and the updated histories of one contact.

    Combines ``normal_force``, ``adhesion_pull``, ``tangential_force`` and ``rolling_torque``;
    the histories are zero whenever the surfaces do not overlap. ``inv_inertia_sum`` is
    1/I_i + 1/I_j (1/I_i against a body), so I_r = 1 / inv_inertia_sum.
    """
    gap = m.adhesion_range * r_eff
    fc = wp.vec3(0.0)
    mr = wp.vec3(0.0)
    ht = wp.vec3(0.0)
    hr = wp.vec3(0.0)
    if delta > -gap:
        vn = wp.dot(v_rel, nrm)
        fn = float(0.0)  # noqa: UP018 (a Warp dynamic variable)
        if delta > 0.0:
            fn = normal_force(delta, vn, m.kn, m.bn)
        f_coh = adhesion * wp.pi * r_eff * r_eff
        fc = nrm * (fn - adhesion_pull(delta, f_coh, gap))
        if delta > 0.0:
            f_load = wp.max(fn, 0.0)
            vt = v_rel - nrm * vn
            ft, ht = tangential_force(h_t, vt, nrm, dt, m.ks, m.bs, mu * f_load + f_coh)
            fc = fc + ft
            if mu_r > 0.0:
                kr = ROLLING_STIFFNESS_FACTOR * m.kn * mu_r * mu_r * r_eff * r_eff
                cr = 2.0 * m.rolling_damping * wp.sqrt(kr / inv_inertia_sum)
                mr, hr = rolling_torque(h_r, w_rel, nrm, dt, kr, cr, mu_r * r_eff * f_load)
    return fc, mr, ht, hr


# --------------------------------------------------------------------------- contact kernel


@wp.func
def slot_contact(
    k: int,
    i: int,
    n_particles: int,
    m: Material,
    xi: wp.vec3,
    vi: wp.vec3,
    wi: wp.vec3,
    ri: float,
    inv_ii: float,
    reach_factor: float,
    row: int,
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    w: wp.array[wp.vec3],
    radius: wp.array[float],
    inv_inertia: wp.array[float],
    nbr: wp.array2d[wp.int32],
    hist_t: wp.array2d[wp.vec3],
    hist_r: wp.array2d[wp.vec3],
    body_kind: wp.array[wp.int32],
    body_x: wp.array[wp.vec3],
    body_q: wp.array[wp.quat],
    body_dims: wp.array[wp.vec3],
    body_vel: wp.array[wp.vec3],
    body_omega: wp.array[wp.vec3],
    body_mu: wp.array[float],
    body_mu_r: wp.array[float],
    body_adhesion: wp.array[float],
    dt: float,
    half: int,
    force: wp.array[wp.vec3],
    torque: wp.array[wp.vec3],
    body_force: wp.array2d[wp.vec3],
    body_torque: wp.array2d[wp.vec3],
    f_in: wp.vec3,
    t_in: wp.vec3,
):
    """The contact in slot k of particle i's list (a particle or a body): its force and torque
    on i added to (f_in, t_in), which are returned; the histories updated (dt > 0), the
    reaction scattered to j (``half``) or to the body's accumulator row."""
    f = f_in
    t = t_in
    # histories are read only for slots within interaction range: a contact always crosses
    # the adhesive gap (where its history is zeroed) before leaving it, as v dt << gap
    j = nbr[k, i]
    zero = wp.vec3(0.0)
    if j < n_particles:
        rj = radius[j]
        d = xi - x[j]
        dist2 = wp.length_sq(d)
        reach = (ri + rj) * reach_factor
        if dist2 < reach * reach and dist2 > 0.0:
            dist = wp.sqrt(dist2)
            delta = ri + rj - dist
            r_eff = ri * rj / (ri + rj)
            if delta > -m.adhesion_range * r_eff:
                nrm = d / dist
                a_i = ri - 0.5 * delta
                wj = w[j]
                v_rel = (vi - v[j]) - wp.cross(a_i * wi + (rj - 0.5 * delta) * wj, nrm)
                h_t = hist_t[k, i]
                h_r = zero
                if m.mu_r > 0.0:
                    h_r = hist_r[k, i]
                fc, mr, ht, hr = contact_law(
                    m,
                    delta,
                    nrm,
                    v_rel,
                    wi - wj,
                    r_eff,
                    inv_ii + inv_inertia[j],
                    m.mu,
                    m.mu_r,
                    m.adhesion,
                    h_t,
                    h_r,
                    dt,
                )
                f = f + fc
                t = t + wp.cross(-a_i * nrm, fc) + mr
                if half != 0:
                    a_j = rj - 0.5 * delta
                    wp.atomic_add(force, j, -fc)
                    wp.atomic_add(torque, j, wp.cross(-a_j * nrm, fc) - mr)
                if dt > 0.0:
                    # write only live or just-ended histories
                    if wp.length_sq(ht) > 0.0 or wp.length_sq(h_t) > 0.0:
                        hist_t[k, i] = ht
                    if wp.length_sq(hr) > 0.0 or wp.length_sq(h_r) > 0.0:
                        hist_r[k, i] = hr
    else:
        b = j - n_particles
        xb = body_x[b]
        dist, nrm, cp = body_closest(body_kind[b], xb, body_q[b], body_dims[b], xi)
        delta = ri - dist
        if delta > -m.adhesion_range * ri:
            mu = m.mu
            mu_r = m.mu_r
            if body_mu[b] >= 0.0:
                mu = body_mu[b]
            if body_mu_r[b] >= 0.0:
                mu_r = body_mu_r[b]
            a_i = ri - 0.5 * delta
            pc = xi - a_i * nrm
            wb = body_omega[b]
            v_rel = vi - wp.cross(a_i * wi, nrm) - (body_vel[b] + wp.cross(wb, pc - xb))
            h_t = hist_t[k, i]
            h_r = zero
            if mu_r > 0.0:
                h_r = hist_r[k, i]
            fc, mr, ht, hr = contact_law(
                m,
                delta,
                nrm,
                v_rel,
                wi - wb,
                ri,
                inv_ii,
                mu,
                mu_r,
                m.adhesion * body_adhesion[b],
                h_t,
                h_r,
                dt,
            )
            if wp.length_sq(fc) > 0.0 or wp.length_sq(mr) > 0.0:
                f = f + fc
                t = t + wp.cross(-a_i * nrm, fc) + mr
                wp.atomic_add(body_force, row, b, -fc)
                wp.atomic_add(body_torque, row, b, wp.cross(pc - xb, -fc) - mr)
            if dt > 0.0:
                if wp.length_sq(ht) > 0.0 or wp.length_sq(h_t) > 0.0:
                    hist_t[k, i] = ht
                if wp.length_sq(hr) > 0.0 or wp.length_sq(h_r) > 0.0:
                    hist_r[k, i] = hr

    return f, t


@wp.kernel
def contact_forces(
    n_particles: int,
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    w: wp.array[wp.vec3],
    radius: wp.array[float],
    inv_inertia: wp.array[float],
    mat: wp.array[Material],
    nbr: wp.array2d[wp.int32],
    count: wp.array[wp.int32],
    hist_t: wp.array2d[wp.vec3],
    hist_r: wp.array2d[wp.vec3],
    body_kind: wp.array[wp.int32],
    body_x: wp.array[wp.vec3],
    body_q: wp.array[wp.quat],
    body_dims: wp.array[wp.vec3],
    body_vel: wp.array[wp.vec3],
    body_omega: wp.array[wp.vec3],
    body_mu: wp.array[float],
    body_mu_r: wp.array[float],
    body_adhesion: wp.array[float],
    dt: float,
    half: int,
    force: wp.array[wp.vec3],
    torque: wp.array[wp.vec3],
    body_force: wp.array2d[wp.vec3],
    body_torque: wp.array2d[wp.vec3],
):
    """Sum the contact forces and torques on each particle and update its contact histories.

    The velocity of i at the contact point is v_i + w_i x (-a_i n) with a_i = r_i - delta / 2.
    With ``dt = 0`` the histories keep their values (a pure evaluation of the current state).
    Reactions on bodies (force at the contact point, rolling couple) are added atomically into
    row ``i % rows`` of ``body_force`` / ``body_torque`` (rows > 1 spreads the atomics of
    thousands of wall contacts over several addresses on a GPU).
    ``half = 1``: the list holds each pair once (j > i); the reaction -F and the torque
    (a_j n) x (-F) - M_r are scattered to j and every sum is atomic (force / torque pre-zeroed).
    ``half = 0``: full list, each thread stores only its own particle's sums.
    """
    i = wp.tid()
    m = mat[0]
    xi = x[i]
    vi = v[i]
    wi = w[i]
    ri = radius[i]
    inv_ii = inv_inertia[i]
    # R_eff <= (r_i + r_j) / 4, so this bounds the adhesive reach without a division
    reach_factor = 1.0 + 0.25 * m.adhesion_range
    f = wp.vec3(0.0)
    t = wp.vec3(0.0)
    row = i % body_force.shape[0]

    for k in range(count[i]):
        f, t = slot_contact(
            k, i, n_particles, m, xi, vi, wi, ri, inv_ii, reach_factor, row, x, v, w, radius,
            inv_inertia, nbr, hist_t, hist_r, body_kind, body_x, body_q, body_dims, body_vel,
            body_omega, body_mu, body_mu_r, body_adhesion, dt, half, force, torque, body_force,
            body_torque, f, t,
        )  # fmt: skip

    if half != 0:
        wp.atomic_add(force, i, f)
        wp.atomic_add(torque, i, t)
    else:
        force[i] = f
        torque[i] = t


@wp.kernel
def contact_forces_slots(
    n_particles: int,
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    w: wp.array[wp.vec3],
    radius: wp.array[float],
    inv_inertia: wp.array[float],
    mat: wp.array[Material],
    nbr: wp.array2d[wp.int32],
    count: wp.array[wp.int32],
    hist_t: wp.array2d[wp.vec3],
    hist_r: wp.array2d[wp.vec3],
    body_kind: wp.array[wp.int32],
    body_x: wp.array[wp.vec3],
    body_q: wp.array[wp.quat],
    body_dims: wp.array[wp.vec3],
    body_vel: wp.array[wp.vec3],
    body_omega: wp.array[wp.vec3],
    body_mu: wp.array[float],
    body_mu_r: wp.array[float],
    body_adhesion: wp.array[float],
    dt: float,
    half: int,
    force: wp.array[wp.vec3],
    torque: wp.array[wp.vec3],
    body_force: wp.array2d[wp.vec3],
    body_torque: wp.array2d[wp.vec3],
):
    """``contact_forces`` with one thread per list slot (``capacity x n`` threads, slot k of
    particle i at tid = k n + i) instead of one per particle: the same contact law, each
    slot's force and torque added atomically to its particle (force / torque pre-zeroed).

    On a GPU a co-simulation's tens of thousands of particles fill less than one wave of
    threads, each looping over its dozen or so slots one global load after another; a thread
    per slot puts about 30 times as many loads in flight. Sums in atomic order: the particle
    forces agree with ``contact_forces`` to rounding, not bit for bit.
    """
    tid = wp.tid()
    i = tid % n_particles
    k = tid // n_particles
    if k < count[i]:
        m = mat[0]
        reach_factor = 1.0 + 0.25 * m.adhesion_range
        f, t = slot_contact(
            k, i, n_particles, m, x[i], v[i], w[i], radius[i], inv_inertia[i], reach_factor,
            i % body_force.shape[0], x, v, w, radius, inv_inertia, nbr, hist_t, hist_r,
            body_kind, body_x, body_q, body_dims, body_vel, body_omega, body_mu, body_mu_r,
            body_adhesion, dt, half, force, torque, body_force, body_torque, wp.vec3(0.0),
            wp.vec3(0.0),
        )  # fmt: skip
        if wp.length_sq(f) > 0.0 or wp.length_sq(t) > 0.0:
            wp.atomic_add(force, i, f)
            wp.atomic_add(torque, i, t)
