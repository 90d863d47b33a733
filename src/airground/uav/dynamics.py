"""Quadrotor Newton-Euler model driven by rotor speeds (eqs 7-9; docs/design.md, "Quadrotor") and its RK4 integrator."""

import math

import numpy as np

from ..jit import kernel
from .params import QuadrotorParams, uav_record

STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi",
               "vx", "vy", "vz", "phi_dot", "theta_dot", "psi_dot")


@kernel
def mixer(w, p):
    """Rotor speeds (4,) rad/s -> (U1, U2, U3, U4, Omega), eq 9."""
    w1s = w[0] * w[0]
    w2s = w[1] * w[1]
    w3s = w[2] * w[2]
    w4s = w[3] * w[3]
    U1 = p.b * (w1s + w2s + w3s + w4s)
    U2 = p.L * p.b * (w2s - w4s)
    U3 = p.L * p.b * (w3s - w1s)
    U4 = p.d * (w1s - w2s + w3s - w4s)
    Omega = -w[0] + w[1] - w[2] + w[3]
    return U1, U2, U3, U4, Omega


@kernel
def inverse_mixer(U1, U2, U3, U4, p, out):
    """(U1..U4) -> rotor speeds in out (4,), each squared speed clipped to [0, w_max^2] (eq 9 inverted).

    Returns the number of rotors that were clipped (saturation is real: the plant sees the clipped speeds).
    """
    a = U1 / (4.0 * p.b)
    r = 1.0 / (2.0 * p.L * p.b)
    y = U4 / (4.0 * p.d)
    sq0 = a - U3 * r + y
    sq1 = a + U2 * r - y
    sq2 = a + U3 * r + y
    sq3 = a - U2 * r - y
    wmax2 = p.w_max * p.w_max
    clipped = 0
    for k, s in enumerate((sq0, sq1, sq2, sq3)):
        if s < 0.0:
            s = 0.0
            clipped += 1
        elif s > wmax2:
            s = wmax2
            clipped += 1
        out[k] = math.sqrt(s)
    return clipped


@kernel
def rhs(x, w, p, out):
    """State derivative of eqs 7-8 written into out (12,); x is [X Y Z phi theta psi] and their rates."""
    U1, U2, U3, U4, Omega = mixer(w, p)
    phi = x[3]
    theta = x[4]
    psi = x[5]
    dphi = x[9]
    dtheta = x[10]
    dpsi = x[11]
    cphi = math.cos(phi)
    sphi = math.sin(phi)
    cth = math.cos(theta)
    sth = math.sin(theta)
    cpsi = math.cos(psi)
    spsi = math.sin(psi)
    Ixx = p.Ixx
    Iyy = p.Iyy
    Izz = p.Izz
    Jp = p.Jp
    a = U1 / p.m
    out[0] = x[6]
    out[1] = x[7]
    out[2] = x[8]
    out[3] = dphi
    out[4] = dtheta
    out[5] = dpsi
    out[6] = (cphi * sth * cpsi + sphi * spsi) * a
    out[7] = (cphi * sth * spsi - sphi * cpsi) * a
    out[8] = cphi * cth * a - p.g
    out[9] = (Iyy - Izz) / Ixx * dtheta * dpsi - Jp / Ixx * dtheta * Omega + U2 / Ixx
    out[10] = (Izz - Ixx) / Iyy * dphi * dpsi + Jp / Iyy * dphi * Omega + U3 / Iyy
    out[11] = (Ixx - Iyy) / Izz * dphi * dtheta + U4 / Izz


@kernel(allocates=True)
def rk4_step(x, w, dt, p, work=None):
    """One classical Runge-Kutta step of eqs 7-8 with the rotor speeds w held over the step; in place.
    work: scratch (5, 12) for the four slopes and the stage state, which a caller that steps many times
    passes to save their allocation each step (about half of the step's time); the numbers are the same."""
    if work is None:
        work = np.empty((5, 12))
    rk4(x, w, dt, p, work)


@kernel(uncounted=True)
def rk4(x, w, dt, p, work):
    """rk4_step with its scratch work (5, 12) given: what a loop calls at every UAV step. (Uncounted: a counted
    kernel counts a reference to every array it is passed and every row of work it takes, some forty atomic
    counts a step, more than the arithmetic.)"""
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    rhs(x, w, p, k1)
    for i in range(12):
        tmp[i] = x[i] + 0.5 * dt * k1[i]
    rhs(tmp, w, p, k2)
    for i in range(12):
        tmp[i] = x[i] + 0.5 * dt * k2[i]
    rhs(tmp, w, p, k3)
    for i in range(12):
        tmp[i] = x[i] + dt * k3[i]
    rhs(tmp, w, p, k4)
    for i in range(12):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


def _as_vector(name, v, n):
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    return a


def quadrotor_rhs(t, x, w, params: QuadrotorParams = QuadrotorParams()):
    """State derivative (12,) of the quadrotor, eqs 7-9.

    t: time (s, unused: the model is time invariant); x: (12,) state
    [X, Y, Z, phi, theta, psi, X', Y', Z', phi', theta', psi'] in the world frame, Z up;
    w: (4,) rotor speeds, rad/s; params: QuadrotorParams.
    """
    x = _as_vector("x (quadrotor state)", x, 12)
    w = _as_vector("w (rotor speeds)", w, 4)
    out = np.empty(12)
    rhs(x, w, uav_record(params), out)
    return out


def rotor_inputs(w, params: QuadrotorParams = QuadrotorParams()):
    """Eq 9: rotor speeds (4,) -> array [U1, U2, U3, U4, Omega]."""
    w = _as_vector("w (rotor speeds)", w, 4)
    return np.array(mixer(w, uav_record(params)))


def rotor_speeds(U, params: QuadrotorParams = QuadrotorParams()):
    """Eq 9 inverted: [U1, U2, U3, U4] -> rotor speeds (4,), clipped to [0, w_max]."""
    U = _as_vector("U (U1..U4)", U, 4)
    out = np.empty(4)
    inverse_mixer(U[0], U[1], U[2], U[3], uav_record(params), out)
    return out
