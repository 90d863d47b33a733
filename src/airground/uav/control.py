"""Cascaded quadrotor controller (docs/design.md, "Quadrotor"): position PID with feedforward (eq 11) ->
U1, phi_d, theta_d (eq 12) -> attitude PID (eq 10) -> inverse mixer (eq 9)."""

import math

from ..jit import kernel
from .dynamics import inverse_mixer
from .params import UAVGains  # noqa: F401  (the controller's gains live with the other parameters)

# Integrator state of the controller: x, y, z position errors, then phi, theta, psi errors.
N_INTEGRATORS = 6


@kernel
def _clamp(v, lo, hi):
    return lo if v < lo else (hi if v > hi else v)


@kernel
def _outer_axis(a, x, integ, ref, dt, kp, ki, kd, limit):
    """Eq 11 along axis a: mu_a = a_ref + Kp e + Ki int e + Kd e', its integrator (clamped to +-limit)
    updated in place."""
    e = ref[a] - x[a]
    de = ref[3 + a] - x[6 + a]
    integ[a] = _clamp(integ[a] + e * dt, -limit, limit)
    return ref[6 + a] + kp * e + ki * integ[a] + kd * de


@kernel
def _attitude_axis(a, x, integ, att_ref, dt, inertia, p):
    """Eq 10 about axis a: U = I (Kp e + Ki int e - Kd rate) (the yaw error wrapped), its integrator updated
    in place."""
    e = att_ref[a] - x[3 + a]
    if a == 2:
        e = math.atan2(math.sin(e), math.cos(e))
    integ[3 + a] = _clamp(integ[3 + a] + e * dt, -p.att_int_limit, p.att_int_limit)
    return inertia * (p.kp_att * e + p.ki_att * integ[3 + a] - p.kd_att * x[9 + a])


@kernel
def control(x, integ, ref, dt, p, w_out, att_ref):
    """One controller update with the gains and quadrotor of p (brain.records.UAV_PARAMS). x (12,) state; integ (6,)
    integrators, updated in place; ref (9,) position, velocity, acceleration references; writes rotor speeds into
    w_out (4,) and [phi_d, theta_d, psi_d] into att_ref (3,). Returns how many rotors saturated. (Scalars, no
    arrays: it runs at every UAV step.)"""
    # Outer loop, eq 11.
    mu0 = _outer_axis(0, x, integ, ref, dt, p.kp_xy, p.ki_xy, p.kd_xy, p.pos_int_limit)
    mu1 = _outer_axis(1, x, integ, ref, dt, p.kp_xy, p.ki_xy, p.kd_xy, p.pos_int_limit)
    mu2 = _outer_axis(2, x, integ, ref, dt, p.kp_z, p.ki_z, p.kd_z, p.pos_int_limit)
    g = p.g
    m = p.m
    # Keep the commanded thrust upward and the commanded tilt within tilt_max, preserving direction.
    vert = max(mu2 + g, 0.1 * g)
    horiz = math.sqrt(mu0 * mu0 + mu1 * mu1)
    hmax = vert * math.tan(p.tilt_max)
    if horiz > hmax:
        mu0 *= hmax / horiz
        mu1 *= hmax / horiz
    # Eq 12 with constant psi_d.
    psi_d = p.psi_d
    U1 = m * math.sqrt(mu0 * mu0 + mu1 * mu1 + vert * vert)
    s = _clamp(m * (mu0 * math.sin(psi_d) - mu1 * math.cos(psi_d)) / U1, -1.0, 1.0)
    phi_d = _clamp(math.asin(s), -p.tilt_max, p.tilt_max)
    theta_d = _clamp(math.atan2(mu0 * math.cos(psi_d) + mu1 * math.sin(psi_d), vert),
                     -p.tilt_max, p.tilt_max)
    att_ref[0] = phi_d
    att_ref[1] = theta_d
    att_ref[2] = psi_d
    # Inner loop, eq 10.
    U2 = _attitude_axis(0, x, integ, att_ref, dt, p.Ixx, p)
    U3 = _attitude_axis(1, x, integ, att_ref, dt, p.Iyy, p)
    U4 = _attitude_axis(2, x, integ, att_ref, dt, p.Izz, p)
    return inverse_mixer(U1, U2, U3, U4, p, w_out)
