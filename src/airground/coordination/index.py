"""Neighbour queries for the coordination laws, in two interchangeable forms that give the same answers:
a straightforward scan of every other robot (O(N) per query) and a uniform grid of cells (O(1) per query
for a bounded radius), so that a step of N robots costs O(N log N), not O(N^2).

A grid is a tuple (keys, order, meta, table): order lists the robots sorted by cell key, keys their sorted
keys, meta = [x0, y0, h, n_rows, n_valid], table a hash table of the occupied cells ([key, lo, hi] rows,
key -1 for a free slot; capacity a power of two). h = 0 means "no grid": every query scans all robots.
Ties between equal distances go to the lower robot index in both forms.
"""

import math

import numpy as np

from ..jit import kernel

# Cell coordinates are clamped to this range so that far-away robots cannot overflow a key.
_MAX_CELL = 1 << 30
_INVALID = np.iinfo(np.int64).max


def no_grid(n):
    """The grid that makes every query a full scan."""
    return np.zeros(n, dtype=np.int64), np.arange(n, dtype=np.int64), np.zeros(5), np.full((1, 3), -1, np.int64)


def empty_grid(n):
    """Storage for a grid of n robots, filled by build_grid (its order starts as a permutation)."""
    cap = 1
    while cap < 2 * n:
        cap *= 2
    return np.zeros(n, dtype=np.int64), np.arange(n, dtype=np.int64), np.zeros(5), np.full((cap, 3), -1, np.int64)


# The relative margin of the squared-distance tests below: far above the rounding of dx * dx + dy * dy and
# of r * r (a few units in the last place), far below any distance that matters.
_SQUARE_MARGIN = 1e-12


@kernel(inline="always")
def surely_farther(dx, dy, r):
    """Whether math.hypot(dx, dy) > r, where the squares alone make it certain (no square root, which the
    walks of the grid pay for every robot they look at); False where they do not: within a relative 1e-12
    of r, NaN, or r outside (1e-150, 1e150), where the caller computes the distance. A test `hypot > r`
    behind it gives the same answers."""
    return dx * dx + dy * dy > r * r * (1.0 + _SQUARE_MARGIN) and 1e-150 < r < 1e150


@kernel(inline="always")
def surely_within(dx, dy, r):
    """Whether math.hypot(dx, dy) <= r, where the squares alone make it certain; False where they do not
    (as surely_farther)."""
    return dx * dx + dy * dy < r * r * (1.0 - _SQUARE_MARGIN) and 1e-150 < r < 1e150


@kernel(inline="always")
def farther(dx, dy, r):
    """math.hypot(dx, dy) > r, the same answer to the bit, the squares deciding wherever they make it certain
    (a test of range that needs no distance)."""
    return not surely_within(dx, dy, r) and (surely_farther(dx, dy, r) or math.hypot(dx, dy) > r)


@kernel
def _cell(v, v0, h):
    c = math.floor((v - v0) / h)
    if c != c:  # NaN
        return 0
    return int(max(-_MAX_CELL, min(c, _MAX_CELL)))


@kernel(inline="always")
def _before(a, b, keys, by_key):
    """Whether a sorts before b (merge_sort)."""
    if by_key:
        return keys[a] < keys[b] or (keys[a] == keys[b] and a < b)
    return a < b


@kernel(allocates=True)
def merge_sort(order, keys, by_key):
    """Sort order (distinct integers) in place: by (keys[o], o) when by_key, else by o itself (keys unread). A
    bottom-up merge sort, O(n log n), with scratch of n.

    The one sort of the kernels, in place of np.sort and np.argsort (airground.jit says why)."""
    n = order.shape[0]
    src = np.empty(n, dtype=np.int64)
    dst = np.empty(n, dtype=np.int64)
    for k in range(n):  # (element by element, as airground.jit asks)
        src[k] = order[k]
    width = 1
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i = lo
            j = mid
            for k in range(lo, hi):
                if j >= hi or (i < mid and not _before(src[j], src[i], keys, by_key)):
                    dst[k] = src[i]
                    i += 1
                else:
                    dst[k] = src[j]
                    j += 1
        src, dst = dst, src
        width *= 2
    for k in range(n):
        order[k] = src[k]


@kernel(uncounted=True)
def sort_rows(raw, order):
    """Sort order (distinct rows of raw: all of them, or the rows an inbox holds) by (raw[row], row), in
    place.

    Robots move little between steps, so last step's order is nearly sorted: insertion sort finishes in
    about N moves. When it would take more than 4 N, a merge sort takes over. Either way the result is the
    same order."""
    n = order.shape[0]
    budget = 4 * n
    moves = 0
    for k in range(1, n):
        j = order[k]
        key = raw[j]
        m = k - 1
        while m >= 0 and (raw[order[m]] > key or (raw[order[m]] == key and order[m] > j)):
            order[m + 1] = order[m]
            m -= 1
            moves += 1
            if moves > budget:
                order[m + 1] = j  # the same rows again, then sort them all
                merge_sort(order, raw, True)
                return
        order[m + 1] = j


@kernel
def _slot(key, mask):
    return ((key * 0x9E3779B1) ^ (key >> 29)) & mask


@kernel(allocates=True)
def build_grid(pos, valid, h, keys, order, meta, table):
    """Fill (keys, order, meta, table) with a grid of cell size h over the valid rows of pos (N, 2, or wider:
    columns 0 and 1 are read, so that poses (N, 3) need no slice, which would compile a second copy of every
    query for its strided layout); order must hold a permutation of the rows (the last step's order, or any)."""
    n = pos.shape[0]
    x0 = math.inf
    y0 = math.inf
    for j in range(n):
        if valid[j]:
            x0 = min(x0, pos[j, 0])
            y0 = min(y0, pos[j, 1])
    rows = _MAX_CELL + 1
    raw = np.empty(n, dtype=np.int64)
    for j in range(n):
        if valid[j] and math.isfinite(pos[j, 0]) and math.isfinite(pos[j, 1]):
            raw[j] = _cell(pos[j, 0], x0, h) * rows + _cell(pos[j, 1], y0, h)
        else:
            raw[j] = _INVALID
    sort_rows(raw, order)
    for k in range(n):
        keys[k] = raw[order[k]]
    meta[0] = x0
    meta[1] = y0
    meta[2] = h
    meta[3] = rows
    table[:, 0] = -1
    mask = table.shape[0] - 1
    k = 0
    while k < n and keys[k] != _INVALID:
        lo = k
        while k < n and keys[k] == keys[lo]:
            k += 1
        s = _slot(keys[lo], mask)
        while table[s, 0] != -1:
            s = (s + 1) & mask
        table[s, 0] = keys[lo]
        table[s, 1] = lo
        table[s, 2] = k
    meta[4] = k


@kernel(uncounted=True)
def _hashed_cell(table, cx, cy, rows):
    """Range [lo, hi) of the sorted robots in cell (cx, cy)."""
    if cx < 0 or cy < 0 or cx > _MAX_CELL or cy > _MAX_CELL:
        return 0, 0
    key = cx * int(rows) + cy
    mask = table.shape[0] - 1
    s = _slot(key, mask)
    while True:
        stored = table[s, 0]
        if stored == key:
            return table[s, 1], table[s, 2]
        if stored == -1:
            return 0, 0
        s = (s + 1) & mask


@kernel
def _better(d, j, best_d, best_j):
    return d < best_d or (d == best_d and j < best_j)


@kernel
def _keep_two(d, j, j1, d1, j2, d2):
    """The two nearest so far, (j1, d1) before (j2, d2), after seeing robot j at distance d."""
    if _better(d, j, d1, j1):
        return j, d, j1, d1
    if _better(d, j, d2, j2):
        return j1, d1, j, d
    return j1, d1, j2, d2


@kernel
def _scan_two(i, px, py, pos, valid):
    """nearest_two by a scan of every row."""
    j1 = -1
    j2 = -1
    d1 = math.inf
    d2 = math.inf
    for j in range(pos.shape[0]):
        if j == i or not valid[j]:
            continue
        j1, d1, j2, d2 = _keep_two(math.hypot(pos[j, 0] - px, pos[j, 1] - py), j, j1, d1, j2, d2)
    return j1, d1, j2, d2


@kernel
def nearest_two(i, px, py, pos, valid, grid):
    """Indices and distances (j1, d1, j2, d2) of the two nearest valid rows of pos other than i;
    j = -1 and d = inf where there is none.

    The one query without a radius (the paper's two nearest neighbours may be anywhere): the grid's cells in
    rings of growing size around i, until the second nearest is nearer than any cell not yet seen."""
    keys, order, meta, table = grid
    j1 = -1
    j2 = -1
    d1 = math.inf
    d2 = math.inf
    h = meta[2]
    if h == 0.0:
        return _scan_two(i, px, py, pos, valid)
    cx = _cell(px, meta[0], h)
    cy = _cell(py, meta[1], h)
    n_valid = int(meta[4])
    seen = 0
    ring = 0
    while True:
        for ix in range(cx - ring, cx + ring + 1):
            for iy in range(cy - ring, cy + ring + 1):
                if max(abs(ix - cx), abs(iy - cy)) != ring:
                    continue
                lo, hi = _hashed_cell(table, ix, iy, meta[3])
                for k in range(lo, hi):
                    seen += 1
                    j = order[k]
                    if j == i:
                        continue
                    j1, d1, j2, d2 = _keep_two(math.hypot(pos[j, 0] - px, pos[j, 1] - py), j, j1, d1, j2, d2)
        # Every robot not yet seen is at least ring * h away (the robot sits inside its own cell).
        if (j2 >= 0 and d2 <= ring * h) or seen >= n_valid:
            return j1, d1, j2, d2
        ring += 1
        if ring * ring > 4 * n_valid + 16:  # far from everybody: a scan is cheaper than more rings
            return _scan_two(i, px, py, pos, valid)


@kernel
def _rings(radius, h):
    return int(math.ceil(radius / h))


@kernel(uncounted=True)
def cells_around(px, py, radius, meta):
    """Cell ranges (x_lo, x_hi, y_lo, y_hi) that hold every robot within radius of (px, py); a single
    pseudo-cell (everyone) when there is no grid. With cell_members, the walk of a grid from meta = grid[2]:
    gather's, and network.links.receive_links' over the senders' grid."""
    h = meta[2]
    if h == 0.0:
        return 0, 0, 0, 0
    r = _rings(radius, h)
    cx = _cell(px, meta[0], h)
    cy = _cell(py, meta[1], h)
    return cx - r, cx + r, cy - r, cy + r


@kernel(uncounted=True)
def cell_members(table, ix, iy, meta, n):
    """Range [lo, hi) into the grid's order of the robots in cell (ix, iy); all n when there is no grid."""
    if meta[2] == 0.0:
        return 0, n
    return _hashed_cell(table, ix, iy, meta[3])


# The cosine below which a velocity runs along the edge of the safety disc rather than into it (in_region).
TANGENT_COS = 1e-9


@kernel
def in_region(dx, dy, d, vx, vy, speed, radius, cos_half, guard):
    """Whether a robot at offset (dx, dy), distance d, lies in the collision prediction region along
    (vx, vy) of the given speed: the sector of that radius along v whose half-angle has the cosine cos_half,
    and the half of the disc of radius guard that v approaches (where the safety brake would stop the
    robot). A velocity along the tangent of that disc, to rounding (as the steering round a silent robot
    gives, coordination.avoidance), runs past the robot and does not approach it."""
    approach = dx * vx + dy * vy
    return (d < radius and (d < 1e-12 or approach >= cos_half * d * speed)) or (
        d < guard and approach > TANGENT_COS * d * speed)


@kernel(inline="always")
def row_of(rows, q, n):
    """Row q of an inbox's ascending rows (brain.inbox.Inbox.rows) in a team of n: q itself when they are every
    row, so that a loop over every row needs no look-up (and a compiler can vectorise it)."""
    return q if rows.shape[0] == n else rows[q]


@kernel(uncounted=True)
def build_slots(cx, cy, pos, valid, rows, slots):
    """The even slots on a circle around (cx, cy) for the valid rows of pos (N, 2) among rows (those an
    inbox may hold: brain.inbox.Inbox.rows), into slots = (rank, order, bearing, meta) from empty_slots.

    rank[j]: place of robot j in the counter-clockwise order of bearings, counted from the valid robot of
    lowest index (-1 if not valid; the rows not in rows must hold -1 already); meta = [cx, cy, phi, m, 1]
    with m the number of valid robots and phi the circular mean of bearing_j - 2 pi rank_j / m. The slot of
    robot j is phi + 2 pi rank_j / m: the even m-gon nearest (in the mean) to where the robots are, keeping
    their order around the circle. Every robot that received the same messages computes the same slots.
    order[:len(rows)] holds the same rows in last call's order, so the sort is nearly done already."""
    rank, order, bearing, meta = slots
    first = -1
    m = 0
    for q in range(rows.shape[0]):
        j = row_of(rows, q, pos.shape[0])
        rank[j] = -1
        if valid[j]:
            bearing[j] = math.atan2(pos[j, 1] - cy, pos[j, 0] - cx)
            m += 1
            if first < 0 or j < first:
                first = j
        else:
            bearing[j] = math.inf
    sort_rows(bearing, order[:rows.shape[0]])
    k0 = 0
    for k in range(m):
        if order[k] == first:
            k0 = k
    sx = 0.0
    sy = 0.0
    for k in range(m):
        j = order[k]
        rank[j] = (k - k0) % m
        offset = bearing[j] - 2.0 * math.pi * rank[j] / m
        sx += math.cos(offset)
        sy += math.sin(offset)
    meta[0] = cx
    meta[1] = cy
    meta[2] = math.atan2(sy, sx) if math.hypot(sx, sy) > 1e-9 * m else (bearing[first] if m > 0 else 0.0)
    meta[3] = m
    meta[4] = 1.0


@kernel
def _arc_holds(x, lo, length, period):
    """Whether x lies on the arc [lo, lo + length] of a circle of circumference period (x at lo may come
    out of the modulo as period, just below a whole turn)."""
    v = (x - lo) % period
    return v <= length + 1e-12 or v >= period - 1e-12


@kernel(inline="always")
def fell_silent(sent, valid, j):
    """Whether robot j fell silent: a message from it is held (sent[j] >= 0, its send time) and it is no
    longer valid (too old, brain.inbox.heard). A failed robot is one that fell silent, and stands for ever."""
    return sent[j] >= 0.0 and not valid[j]


@kernel(allocates=True)
def keep_clear(slots, pos, sent, valid, rows, d, clear):
    """Turn the even slots of build_slots (on the circle of radius d) so that no slot lies within clear of
    a robot that fell silent (sent[j] >= 0: a message is held, and it is not valid: too old): a failed
    robot stands where it stopped for ever, and a slot beside it would hold its robot short, braking, and
    every other one with it. No turn while none is needed; otherwise, of the ends of the arcs of clearing
    turns, the one that brings the slot of rank 0 (the valid robot of lowest index) nearest to that robot
    (_clear_turn says why). Where no turn clears them all (silent robots close together, or many slots),
    the turn that keeps the slots as far from them as can be: the largest clearance below clear that some
    turn keeps, by bisection."""
    rank, _, bearing, meta = slots
    m = int(meta[3])
    if m < 1:
        return
    n_silent = 0
    for q in range(rows.shape[0]):
        if fell_silent(sent, valid, row_of(rows, q, pos.shape[0])):
            n_silent += 1
    if n_silent == 0:
        return
    ref = 0.0  # the bearing of the robot of rank 0
    for q in range(rows.shape[0]):
        j = row_of(rows, q, pos.shape[0])
        if rank[j] == 0:
            ref = bearing[j]
    lo = np.empty(n_silent)
    length = np.empty(n_silent)
    best = _clear_turn(meta, ref, pos, sent, valid, rows, d, clear, lo, length)
    if best == math.inf:
        low, high = 0.0, clear  # no clearance at all: every turn keeps it, the first of them no turn
        best = 0.0
        for _ in range(40):
            mid = 0.5 * (low + high)
            tau = _clear_turn(meta, ref, pos, sent, valid, rows, d, mid, lo, length)
            if tau < math.inf:
                low, best = mid, tau
            else:
                high = mid
    meta[2] = meta[2] + best


@kernel
def _clear_turn(meta, ref, pos, sent, valid, rows, d, clear, lo, length):
    """The turn of the slots (meta of build_slots) that keeps every slot at least clear from every silent
    robot among rows (keep_clear), or inf when there is none: 0 if it clears them, else the end of an arc of clearing
    turns that brings the slot of rank 0 nearest to bearing ref, its robot's. lo, length: scratch, one per
    silent robot.

    A silent robot at distance r from the centre, bearing beta, is closer than clear to the slot at bearing
    theta when |theta - beta| < alpha, cos alpha = (r^2 + d^2 - clear^2) / (2 r d). With slots every
    delta = 2 pi / m, a turn tau clears it when (beta - phi - tau) mod delta lies in [alpha, delta - alpha]:
    an arc of allowed turns; the turns that clear them all are where the arcs meet, and their ends are ends
    of single arcs.

    Why rank 0's robot and not the turn of least size: phi is a mean over the robots, and it moves as they
    move. With the least turn, a robot that stands past its slot's end moves the mean towards the other
    end as it closes in, until the slots jump there, and back: two survivors beside two failed UGVs chased
    slots jumping 0.55 rad twice a second for ever. A robot that closes in on its slot only brings the
    slot's end nearer to itself, so the choice, once made, holds."""
    m = int(meta[3])
    cx, cy, phi = meta[0], meta[1], meta[2]
    delta = 2.0 * math.pi / m
    q = 0
    for p in range(rows.shape[0]):
        j = row_of(rows, p, pos.shape[0])
        if not fell_silent(sent, valid, j):
            continue
        r = math.hypot(pos[j, 0] - cx, pos[j, 1] - cy)
        lo[q] = 0.0  # allowed turns of silent robot q: the arc [lo[q], lo[q] + length[q]] mod delta
        length[q] = delta
        if r > 1e-12:
            cos_alpha = (r * r + d * d - clear * clear) / (2.0 * r * d)
            if cos_alpha < 1.0:
                alpha = math.acos(max(-1.0, cos_alpha))
                if 2.0 * alpha >= delta:
                    return math.inf  # it blocks every turn
                u = (math.atan2(pos[j, 1] - cy, pos[j, 0] - cx) - phi) % delta
                lo[q] = u - (delta - alpha)
                length[q] = delta - 2.0 * alpha
        q += 1
    best = math.inf
    best_miss = math.inf
    for c in range(2 * q + 1):
        # Candidates: no turn, then both ends of every arc.
        tau = 0.0
        if c > 0:
            k = (c - 1) // 2
            tau = lo[k] if c % 2 == 1 else lo[k] + length[k]
            tau = (tau + 0.5 * delta) % delta - 0.5 * delta
        ok = True
        for k in range(q):
            if not _arc_holds(tau, lo[k], length[k], delta):
                ok = False
                break
        if not ok:
            continue
        if c == 0:
            return 0.0
        miss = abs((phi + tau - ref + 0.5 * delta) % delta - 0.5 * delta)
        if miss < best_miss:
            best, best_miss = tau, miss
    return best


def empty_slots(n):
    """Storage for the slots of n robots (build_slots). Plain numpy, as empty_grid: only the set-up calls it,
    and as a kernel it cost every first run its compile."""
    return np.full(n, -1, dtype=np.int64), np.arange(n, dtype=np.int64), np.zeros(n), np.zeros(5)


@kernel(allocates=True)
def closest_pair_below(pos, radius, grid):
    """Smallest distance between two rows of pos (N, 2, or wider, as build_grid) if it is below radius, else
    inf: through the grid, each row's nearest by gather (every pair is seen from both ends, which give the same
    distance); without one, or for an infinite radius, a scan of every pair."""
    n = pos.shape[0]
    best = math.inf
    if grid[2][2] == 0.0 or not math.isfinite(radius):
        for i in range(n):
            for j in range(i):
                best = min(best, math.hypot(pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1]))
        return best if best < radius else math.inf
    no_rows = np.empty((0, 6))  # only the distance to the nearest is wanted
    for i in range(n):
        best = min(best, gather(i, pos[i, 0], pos[i, 1], radius, pos, grid, no_rows)[1])
    return best


@kernel(uncounted=True)
def gather(i, px, py, radius, pos, grid, out):
    """The one walk of the grid that every query within a radius filters (sensing, the closest pair):
    [dx, dy, distance, index, vx, vy] of every other robot closer than radius to (px, py), into out (K, 6)
    (vx, vy from pos[:, 2:4] when pos has them, else 0), in the grid's order.

    Returns (m, nearest): how many there are (when m > K only the first K rows were written: gather again
    into K >= m rows) and the distance to the nearest of them (inf if none).

    Compiled without reference counting (it allocates nothing, nor may what it calls): it runs for every
    robot at every step, and counting the references of its six arrays cost more than the walk itself."""
    keys, order, meta, table = grid
    lo_x, hi_x, lo_y, hi_y = cells_around(px, py, radius, meta)
    velocities = pos.shape[1] >= 4
    m = 0
    nearest = math.inf
    for ix in range(lo_x, hi_x + 1):
        for iy in range(lo_y, hi_y + 1):
            lo, hi = cell_members(table, ix, iy, meta, pos.shape[0])
            for k in range(lo, hi):
                j = order[k]
                if j == i:
                    continue
                dx = pos[j, 0] - px
                dy = pos[j, 1] - py
                if surely_farther(dx, dy, radius):
                    continue
                d = math.hypot(dx, dy)
                if d < radius:
                    nearest = min(nearest, d)
                    if m < out.shape[0]:
                        out[m, 0] = dx
                        out[m, 1] = dy
                        out[m, 2] = d
                        out[m, 3] = j
                        out[m, 4] = pos[j, 2] if velocities else 0.0
                        out[m, 5] = pos[j, 3] if velocities else 0.0
                    m += 1
    return m, nearest


@kernel(allocates=True)
def closest_pair(pos, h, grid):
    """Smallest distance between two rows of pos (N, 2, or wider, as build_grid): each row's nearest
    neighbour, found through a grid of cell size h built here (h = 0: a scan of every pair)."""
    n = pos.shape[0]
    everyone = np.ones(n, dtype=np.bool_)
    if h > 0.0:
        build_grid(pos, everyone, h, grid[0], grid[1], grid[2], grid[3])
    else:
        grid[2][2] = 0.0
    best = math.inf
    for i in range(n):
        best = min(best, nearest_two(i, pos[i, 0], pos[i, 1], pos, everyone, grid)[1])
    return best
