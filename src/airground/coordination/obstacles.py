"""Static obstacles for the compiled kernels: circles and simple polygons (convex or not), their distances,
the steering around them shared by every avoidance strategy, and the safety brake in front of them.

The obstacles of a scenario are a tuple (circles, edges, polygons) (pack):
circles (C, 3) [x, y, radius]; edges (E, 4) [x1, y1, x2, y2], the sides of every polygon one after the
other, counter-clockwise (the outside on the right of each side); polygons (P, 2) [first, stop) rows of
edges. Obstacle k < C is circle k, obstacle C + p polygon p.
Near a UGV an obstacle is a few pieces of boundary (near_pieces): the local minima of the distance to it,
each a unit normal and a distance. The steering, the region test, and the constraints of ORCA and of the
barrier functions all work on pieces, so that both walls of a concave corner count.
"""

import math

import numpy as np

from ..jit import kernel
from ..ugv.kinematics import unicycle_step

# A preference decides the side around an obstacle only when the best candidate leans to it by more than
# this cosine; head-on, a UGV turns right (steer_around).
HEAD_ON = 0.1


def no_obstacles():
    """The obstacle tuple of a scenario without obstacles."""
    return np.zeros((0, 3)), np.zeros((0, 4)), np.zeros((0, 2), dtype=np.int64)


def pack(shapes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The obstacle tuple of shapes, each a circle (.center, .radius) or a simple polygon (.vertices in
    either sense, .signed_area > 0 when counter-clockwise): circles first, then the polygons' sides, each
    polygon turned counter-clockwise."""
    circles = [(*o.center, o.radius) for o in shapes if o.radius is not None]
    edges, polygons = [], []
    for o in shapes:
        if o.vertices:
            v = o.vertices if o.signed_area >= 0 else o.vertices[::-1]
            polygons.append((len(edges), len(edges) + len(v)))
            edges += [(*v[k], *v[(k + 1) % len(v)]) for k in range(len(v))]
    return (np.array(circles, dtype=np.float64).reshape(-1, 3), np.array(edges, dtype=np.float64).reshape(-1, 4),
            np.array(polygons, dtype=np.int64).reshape(-1, 2))


@kernel
def segment_param(px, py, x1, y1, x2, y2):
    """Where on the segment from (x1, y1) to (x2, y2) the point nearest to (px, py) lies: 0 at its first
    end, 1 at its second."""
    ex = x2 - x1
    ey = y2 - y1
    length_sq = ex * ex + ey * ey
    if length_sq == 0.0:
        return 0.0
    return min(max(((px - x1) * ex + (py - y1) * ey) / length_sq, 0.0), 1.0)


@kernel
def nearest_on_segment(px, py, x1, y1, x2, y2):
    """Point (x, y) of the segment from (x1, y1) to (x2, y2) nearest to (px, py)."""
    s = segment_param(px, py, x1, y1, x2, y2)
    return x1 + s * (x2 - x1), y1 + s * (y2 - y1)


@kernel
def _nearest_on_circle(px, py, cx, cy, r):
    d = math.hypot(px - cx, py - cy)
    if d < 1e-12:
        return cx + r, cy
    return cx + r * (px - cx) / d, cy + r * (py - cy) / d


@kernel(inline="always")
def n_obstacles(obstacles):
    circles, edges, polygons = obstacles
    return circles.shape[0] + polygons.shape[0]


@kernel(inline="always")
def max_pieces(obstacles):
    """An upper bound on the pieces (near_pieces) of all obstacles: one per circle and per polygon side."""
    circles, edges, polygons = obstacles
    return circles.shape[0] + edges.shape[0]


@kernel
def _inside_polygon(px, py, edges, lo, hi):
    """Crossing-number test: whether (px, py) lies inside the polygon of edges[lo:hi]."""
    inside = False
    for e in range(lo, hi):
        x1, y1, x2, y2 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
        if (y1 > py) != (y2 > py) and px < x1 + (py - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


@kernel
def obstacle_nearest(k, px, py, obstacles):
    """Nearest boundary point (x, y) of obstacle k to (px, py) and the signed distance to it, m (< 0
    inside the obstacle)."""
    circles, edges, polygons = obstacles
    nc = circles.shape[0]
    if k < nc:
        cx, cy, r = circles[k, 0], circles[k, 1], circles[k, 2]
        qx, qy = _nearest_on_circle(px, py, cx, cy, r)
        return qx, qy, math.hypot(px - cx, py - cy) - r
    lo, hi = polygons[k - nc, 0], polygons[k - nc, 1]
    best = math.inf
    bx = 0.0
    by = 0.0
    for e in range(lo, hi):
        qx, qy = nearest_on_segment(px, py, edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3])
        d = math.hypot(px - qx, py - qy)
        if d < best:
            best, bx, by = d, qx, qy
    return bx, by, -best if _inside_polygon(px, py, edges, lo, hi) else best


@kernel
def _side_param(px, py, edges, e):
    return segment_param(px, py, edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3])


@kernel
def _add_piece(px, py, qx, qy, reach, out, p):
    d = math.hypot(px - qx, py - qy)
    if d < reach and d > 1e-12:
        out[p, 0] = (px - qx) / d
        out[p, 1] = (py - qy) / d
        out[p, 2] = d
        return p + 1
    return p


@kernel
def near_pieces(px, py, reach, obstacles, out):
    """Fill out (max_pieces, 3) with [n_x, n_y, d] for each piece of obstacle boundary within distance reach
    of (px, py): the local minima of the distance to each boundary, at distance d along the unit normal n
    from the boundary to the point. A circle has one; a polygon one per side whose nearest point lies
    between its corners and faces the point, and one per convex corner nearest to both its sides. So a UGV
    in a concave corner sees both walls, and one passing a convex corner sees the corner once. Returns
    how many."""
    circles, edges, polygons = obstacles
    p = 0
    for k in range(circles.shape[0]):
        qx, qy = _nearest_on_circle(px, py, circles[k, 0], circles[k, 1], circles[k, 2])
        p = _add_piece(px, py, qx, qy, reach, out, p)
    for k in range(polygons.shape[0]):
        lo, hi = polygons[k, 0], polygons[k, 1]
        for e in range(lo, hi):
            s = _side_param(px, py, edges, e)
            if s == 1.0:
                continue  # its second corner: counted, if at all, as the first corner of the next side
            if s == 0.0 and _side_param(px, py, edges, e - 1 if e > lo else hi - 1) != 1.0:
                continue  # a corner nearest to one side only is not a local minimum
            x1, y1, x2, y2 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
            qx = x1 + s * (x2 - x1)
            qy = y1 + s * (y2 - y1)
            if s > 0.0 and (px - qx) * (y2 - y1) - (py - qy) * (x2 - x1) <= 0.0:
                continue  # a side seen from behind, through the obstacle
            p = _add_piece(px, py, qx, qy, reach, out, p)
    return p


@kernel(uncounted=True)
def clearance(px, py, obstacles):
    """Smallest signed distance (m) from (px, py) to the boundary of any obstacle (inf when there are none)."""
    best = math.inf
    for k in range(n_obstacles(obstacles)):
        best = min(best, obstacle_nearest(k, px, py, obstacles)[2])
    return best


@kernel
def clearances(points, obstacles, out):
    """clearance of every row of points (K, 2) into out (K,)."""
    for k in range(points.shape[0]):
        out[k] = clearance(points[k, 0], points[k, 1], obstacles)
    return out


@kernel
def approaches(pieces, k, vx, vy, horizon, standoff):
    """Whether velocity (vx, vy) would bring a UGV to piece k (near_pieces), inflated by standoff, within
    horizon seconds. A slow approach that ends before (a UGV settling near an obstacle) does not count."""
    approach = -(pieces[k, 0] * vx + pieces[k, 1] * vy)
    return approach > 0.0 and pieces[k, 2] - standoff < horizon * approach


@kernel
def steer_around(vx, vy, mx, my, horizon, standoff, pieces, p):
    """The desired velocity (vx, vy) of a UGV turned along the obstacle boundary it approaches (approaches,
    over pieces[:p] of near_pieces), keeping its speed.

    A velocity that approaches no piece is left alone, so the UGV leaves a boundary once it no longer
    lies between it and where it is going. Otherwise the candidates are the two tangents of each approached
    piece that approach no piece: it takes the one closest to the direction it already moves in (its
    velocity (mx, my)), else to v, else, head-on, the one to its right (the boundary on its left, the same
    sense for every robot, like the paper's region rule). In a concave corner only the tangents leading
    out of it are candidates. No candidate: v is left to the strategy and the brake. Local and memoryless:
    it rounds convex obstacles, concave corners and the U shapes it was tried on, but a trap can hold a
    UGV (see docs/avoidance.md).
    """
    speed = math.hypot(vx, vy)
    hit = False
    for k in range(p):
        hit = hit or approaches(pieces, k, vx, vy, horizon, standoff)
    if not hit:
        return vx, vy
    moving = math.hypot(mx, my)
    best_x = math.nan
    best_y = math.nan
    for rule in range(3):
        # Preference: along its own motion, along v, to the right of v.
        if rule == 0:
            if moving < 1e-9:
                continue
            ax, ay = mx / moving, my / moving
        elif rule == 1:
            ax, ay = vx / speed, vy / speed
        else:
            ax, ay = vy / speed, -vx / speed
        best = -math.inf
        for k in range(p):
            if not approaches(pieces, k, vx, vy, horizon, standoff):
                continue
            for sign in (1.0, -1.0):
                tx = -sign * pieces[k, 1] * speed
                ty = sign * pieces[k, 0] * speed
                score = (tx * ax + ty * ay) / speed
                if score <= best:
                    continue
                free = True
                for j in range(p):
                    free = free and not approaches(pieces, j, tx, ty, horizon, standoff)
                if free:
                    best, best_x, best_y = score, tx, ty
        if best >= HEAD_ON or (rule == 2 and best > -math.inf):
            return best_x, best_y
    return vx, vy


@kernel(uncounted=True)
def obstacle_brake(px, py, psi, u1, u2, dt, obstacles, standoff):
    """Safety layer for obstacles under every strategy: u1 = 0 if the step (the exact unicycle arc of u1, u2
    over dt) would end within standoff of an obstacle's boundary and closer to it than now. Each step then
    keeps the signed distance at least min(its start value, standoff); between steps the arc strays at
    most half its length, |u1| dt / 2, closer."""
    if u1 == 0.0:
        return u1
    nx, ny, _ = unicycle_step(px, py, psi, u1, u2, dt)
    for k in range(n_obstacles(obstacles)):
        d_next = obstacle_nearest(k, nx, ny, obstacles)[2]
        if d_next < standoff and d_next < obstacle_nearest(k, px, py, obstacles)[2]:
            return 0.0
    return u1
