"""The 2-D incremental linear programs of ORCA (van den Berg, Guy, Lin and Manocha, "Reciprocal n-body
collision avoidance", 2011; RVO2's Agent.cc), over half-planes inside the speed disc |v| <= radius.

A constraint is a row [point x, point y, direction x, direction y] of lines (L, 4), direction a unit
vector; the allowed side is left of the direction: det(direction, v - point) >= 0. A half-plane n . v >= b
(n a unit vector) is the row [b n_x, b n_y, n_y, -n_x] (halfplane_row).

linear_program2 with direction_opt false returns the point of the disc and the half-planes closest to the
optimisation velocity: the exact solution of the 2-variable QP min |v - v_opt|^2 (each violated constraint
moves the optimum onto its line, where it is a clamped 1-D projection). ORCA and the control barrier
function both use it.
"""

import math

from ..jit import kernel

EPSILON = 1e-5  # RVO2's RVO_EPSILON: lines this close to parallel are taken as parallel


@kernel
def det(ax, ay, bx, by):
    """Determinant of the 2x2 matrix with columns a and b (the z of a x b)."""
    return ax * by - ay * bx


@kernel
def halfplane_row(lines, k, nx, ny, b):
    """Write the half-plane n . v >= b (n a unit vector) as row k of lines."""
    lines[k, 0] = b * nx
    lines[k, 1] = b * ny
    lines[k, 2] = ny
    lines[k, 3] = -nx


@kernel
def violation(lines, k, vx, vy):
    """How far v lies on the forbidden side of line k (> 0: violated)."""
    return det(lines[k, 2], lines[k, 3], lines[k, 0] - vx, lines[k, 1] - vy)


@kernel
def linear_program1(lines, k, radius, opt_x, opt_y, direction_opt):
    """Best point on line k inside the disc and the half-planes of lines[:k]: the one closest to opt, or
    (direction_opt) the one furthest along the unit direction opt. Returns (feasible, x, y)."""
    px, py, dx, dy = lines[k, 0], lines[k, 1], lines[k, 2], lines[k, 3]
    dot = px * dx + py * dy
    discriminant = dot * dot + radius * radius - (px * px + py * py)
    if discriminant < 0.0:
        return False, 0.0, 0.0  # the speed disc lies wholly on the forbidden side
    root = math.sqrt(discriminant)
    t_left = -dot - root
    t_right = -dot + root
    for i in range(k):
        denominator = det(dx, dy, lines[i, 2], lines[i, 3])
        numerator = det(lines[i, 2], lines[i, 3], px - lines[i, 0], py - lines[i, 1])
        if abs(denominator) <= EPSILON:  # (almost) parallel lines
            if numerator < 0.0:
                return False, 0.0, 0.0
            continue
        t = numerator / denominator
        if denominator >= 0.0:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
        if t_left > t_right:
            return False, 0.0, 0.0
    if direction_opt:
        t = t_right if opt_x * dx + opt_y * dy > 0.0 else t_left
    else:
        t = min(max(dx * (opt_x - px) + dy * (opt_y - py), t_left), t_right)
    return True, px + t * dx, py + t * dy


@kernel
def linear_program2(lines, n, radius, opt_x, opt_y, direction_opt):
    """Optimum over the disc of radius and the half-planes lines[:n]: closest to opt, or (direction_opt)
    furthest along the unit direction opt. Returns (fail, x, y): fail = n when every constraint holds,
    else the line on which it became infeasible, with the optimum over the lines before it."""
    if direction_opt:
        rx, ry = opt_x * radius, opt_y * radius
    elif opt_x * opt_x + opt_y * opt_y > radius * radius:
        s = radius / math.hypot(opt_x, opt_y)
        rx, ry = opt_x * s, opt_y * s
    else:
        rx, ry = opt_x, opt_y
    for i in range(n):
        if violation(lines, i, rx, ry) > 0.0:
            ok, x, y = linear_program1(lines, i, radius, opt_x, opt_y, direction_opt)
            if not ok:
                return i, rx, ry
            rx, ry = x, y
    return n, rx, ry


@kernel
def linear_program3(lines, n, n_hard, begin, radius, rx, ry, scratch):
    """When lines[:n] have no common point (linear_program2 failed on line begin): the velocity in the disc
    that violates the soft lines lines[n_hard:n] the least (smallest largest violation), keeping the hard
    lines lines[:n_hard]; (rx, ry) is linear_program2's partial result. scratch: (>= n, 4) work rows."""
    distance = 0.0
    for i in range(begin, n):
        if violation(lines, i, rx, ry) > distance:
            # Project the lines before i onto line i: their bisectors with it bound the least violation.
            m = 0
            for j in range(n_hard):
                for q in range(4):  # (column by column, as airground.jit asks)
                    scratch[m, q] = lines[j, q]
                m += 1
            for j in range(n_hard, i):
                d = det(lines[i, 2], lines[i, 3], lines[j, 2], lines[j, 3])
                if abs(d) <= EPSILON:
                    if lines[i, 2] * lines[j, 2] + lines[i, 3] * lines[j, 3] > 0.0:
                        continue  # parallel, same direction: line i is the tighter bound
                    px = 0.5 * (lines[i, 0] + lines[j, 0])
                    py = 0.5 * (lines[i, 1] + lines[j, 1])
                else:
                    f = det(lines[j, 2], lines[j, 3], lines[i, 0] - lines[j, 0], lines[i, 1] - lines[j, 1]) / d
                    px = lines[i, 0] + f * lines[i, 2]
                    py = lines[i, 1] + f * lines[i, 3]
                ex = lines[j, 2] - lines[i, 2]
                ey = lines[j, 3] - lines[i, 3]
                norm = math.hypot(ex, ey)
                scratch[m, 0] = px
                scratch[m, 1] = py
                scratch[m, 2] = ex / norm
                scratch[m, 3] = ey / norm
                m += 1
            fail, x, y = linear_program2(scratch, m, radius, -lines[i, 3], lines[i, 2], True)
            if fail >= m:
                rx, ry = x, y
            distance = violation(lines, i, rx, ry)
    return rx, ry
