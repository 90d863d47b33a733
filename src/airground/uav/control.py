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
def _outer_axis(e, de, a_ref, integ, dt, kp, ki, kd, limit):
    """Eq 11 along one axis: mu = a_ref + Kp e + Ki int e + Kd e', from the position error e, its rate de and
    the integral integ before the step. Returns (mu, the integral after the step, clamped to +-limit).
    (Scalars: called with an axis number, numba would compile it once for each.)"""
    integ = _clamp(integ + e * dt, -limit, limit)
    return a_ref + kp * e + ki * integ + kd * de, integ


@kernel
def _attitude_axis(e, rate, integ, dt, inertia, p):
    """Eq 10 about one axis: U = I (Kp e + Ki int e - Kd rate), from the attitude error e (the yaw error
    wrapped by the caller), the body rate and the integral before the step. Returns (U, the integral after
    the step, clamped to +-att_int_limit)."""
    integ = _clamp(integ + e * dt, -p.att_int_limit, p.att_int_limit)
    return inertia * (p.kp_att * e + p.ki_att * integ - p.kd_att * rate), integ


@kernel
def control(x, integ, ref, dt, p, w_out, att_ref):
    """One controller update with the gains and quadrotor of p (brain.records.UAV_PARAMS). x (12,) state; integ (6,)
    integrators, updated in place; ref (9,) position, velocity, acceleration references; writes rotor speeds into
    w_out (4,) and [phi_d, theta_d, psi_d] into att_ref (3,). Returns how many rotors saturated. (Scalars, no
    arrays: it runs at every UAV step.)"""
    # Outer loop, eq 11.
    mu0, integ[0] = _outer_axis(ref[0] - x[0], ref[3] - x[6], ref[6], integ[0], dt, p.kp_xy, p.ki_xy, p.kd_xy,
                                p.pos_int_limit)
    mu1, integ[1] = _outer_axis(ref[1] - x[1], ref[4] - x[7], ref[7], integ[1], dt, p.kp_xy, p.ki_xy, p.kd_xy,
                                p.pos_int_limit)
    mu2, integ[2] = _outer_axis(ref[2] - x[2], ref[5] - x[8], ref[8], integ[2], dt, p.kp_z, p.ki_z, p.kd_z,
                                p.pos_int_limit)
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
    e_psi = att_ref[2] - x[5]
    U2, integ[3] = _attitude_axis(att_ref[0] - x[3], x[9], integ[3], dt, p.Ixx, p)
    U3, integ[4] = _attitude_axis(att_ref[1] - x[4], x[10], integ[4], dt, p.Iyy, p)
    U4, integ[5] = _attitude_axis(math.atan2(math.sin(e_psi), math.cos(e_psi)), x[11], integ[5], dt, p.Izz, p)
    return inverse_mixer(U1, U2, U3, U4, p, w_out)
