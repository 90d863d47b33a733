"""UGV control laws: the virtual reference robot, Morin-Samson tracking (eq 5) and parking (eq 6)."""

import math

from ..geometry import sat, sinc, wrap
from ..jit import kernel


@kernel
def reference_inputs(vx, vy, psi_r, v_max, w_max, k_psi, frac):
    """Inputs (u1r, u2r) of the virtual reference robot that steers along the coordination velocity.

    u1r = min(|v|, frac v_max); u2r = sat(k_psi wrap(atan2(v) - psi_r), frac w_max); u2r = 0 at rest.
    """
    speed = math.hypot(vx, vy)
    u1r = min(speed, frac * v_max)
    if u1r < 1e-6:
        return 0.0, 0.0
    return u1r, sat(k_psi * wrap(math.atan2(vy, vx) - psi_r), frac * w_max)


@kernel
def tracking_law(e1, e2, e3, u1r, u2r, k1, k2):
    """Eq 5 (Morin and Samson): u1 = -k1 e1 + u1r cos e3, u2 = -u1r sinc(e3) e2 - k2 e3 + u2r.

    With V = (e1^2 + e2^2 + e3^2)/2 this gives V' = -k1 e1^2 - k2 e3^2.
    """
    return -k1 * e1 + u1r * math.cos(e3), -u1r * sinc(e3) * e2 - k2 * e3 + u2r


@kernel
def parking_law(e1, e2, e3, t, k3, k4):
    """Eq 6, parking at a fixed pose: u1 = -k3 e1, u2 = -k4 e3 + e2^2 sin(t)."""
    return -k3 * e1, -k4 * e3 + e2 * e2 * math.sin(t)


# The dock law's ways (its memory between steps, brain.records.UGV_MEMORY dock_way): the polar law from afar;
# within LINE_REACH of the slot, on the slot's line, or shuttling along it forwards (+1) or backwards (-1).
POLAR = 0.0
ON_LINE = 2.0

# Within this of its slot (m) a docking robot leaves the polar law for the slot's line, the line through the
# slot along the goal heading, and leaves that line's law beyond twice this.
LINE_REACH = 0.03
# Look-ahead of the pursuit of the slot's line (m): the robot closes a sideways error e over about
# LINE_LOOKAHEAD ln(e / near) of travel along the line.
LINE_LOOKAHEAD = 0.01
# Rate of the line's law, in multiples of the dock's rate k: the heading loop's rate, twice the pursuit's.
LINE_GAIN = 10.0
# ... but never more than this fraction of the control step's inverse: a discrete loop that corrects its
# whole error or more in a step overshoots, and from twice it diverges; the line's law, a heading loop and a
# pursuit together, was kept at 0.3, 0.45 being too near that limit (docs/design.md). At ugv_dt = 0.1 s
# LINE_GAIN k would be 3 of it: the robots turned to and fro beside their slots until the run stalled. The
# defaults, k = 3 /s and ugv_dt = 0.01 s, meet it exactly.
LINE_STEP_FRACTION = 0.3


@kernel
def _shuttle_way(ahead, side, lean, off, near, speed, w_max):
    """The way to shuttle along the slot's line (dock_law), +1 forwards or -1 backwards: the quicker, by the
    turn onto its pursuit heading (psig + way lean; off: the goal heading less the robot's) at w_max and the
    distance along the line left once the pursuit has closed the side error (about LINE_LOOKAHEAD
    ln(|side| / near) of travel) at the shuttle's speed. Towards the slot on a tie."""
    run = LINE_LOOKAHEAD * max(math.log(abs(side) / near), 0.0)
    towards = 1.0 if ahead >= 0.0 else -1.0
    best = towards
    least = math.inf
    for way in (towards, -towards):
        cost = abs(wrap(off + way * lean)) / w_max + abs(ahead - way * run) / speed
        if cost < least:
            best = way
            least = cost
    return best


@kernel
def dock_law(dx, dy, psi, psig, k, near, way, v_max, w_max, dt):
    """Dock onto a pose: the point (dx, dy) away in the world frame, arriving with heading psig. way: the way
    it docked at the last step (POLAR at first); returns (u1, u2, way).

    From afar, forwards or backwards, whichever faces the point, by the polar-coordinates law of Aicardi et
    al. 1995 (as in Siegwart and Nourbakhsh): rho = |(dx, dy)|, alpha the angle of the point off the robot's
    axis (off its back when it is behind), beta = psig - psi - alpha the angle of the line to it off the goal
    heading: u1 = +-k rho cos(alpha), u2 = 3 k alpha - k beta. Linearised, (alpha, beta) obey
    s^2 + 2 k s + k^2 = 0 and rho decays at k: every error at the one rate k, the robot meeting the goal
    heading as it arrives instead of turning in place after.

    Within LINE_REACH its angles lose their meaning: a slot that moves by a millimetre (the polygon turns
    while the last robots arrive) swings the angle to it by a radian, and the robot turned about at w_max
    for seconds a millimetre from its slot (in a random team of 40: 330 degrees, 7 s). There it docks on the
    slot's line instead (docs/design.md, "The even law: docking onto the slot"), with a the slot's distance
    ahead along psig and e its distance to the left of it, at the rate K = LINE_GAIN k, at most
    LINE_STEP_FRACTION / dt (dt: the control step, s):
    - |e| < near / 2 (near once ON_LINE: the side error well within the spacing test): ON_LINE, it turns to
      psig at K and corrects the distance along its axis at K, driving only once within 0.5 rad of psig and
      where the drive, a heading err off the line, would not drift it out of near sideways;
    - else it shuttles along the line, way +1 forwards or -1 backwards, chosen once (_shuttle_way: the way
      that needs the shorter turn, the distance along the line left over weighing little). It pursues the
      line at LINE_LOOKAHEAD ahead, heading psig + way atan(e / LINE_LOOKAHEAD) at K, at the speed
      K LINE_LOOKAHEAD / 2 (the pursuit at half the heading loop's rate), driving only once within
      0.5 rad of that heading.
    A unicycle cannot step sideways: this is the parallel parking of a millimetre.

    Where the law asks for more than |u1| <= v_max or |u2| <= w_max, both inputs are scaled down by one
    factor: for the unicycle, which has no drift, that only slows time, so the robot follows the very path
    of the unlimited law.
    (Clipping the turn alone bends the path instead: a few millimetres from the slot, where the angles are
    large and u2 asks many times w_max, the robot swung about at w_max for seconds.)"""
    rho = math.hypot(dx, dy)
    if rho < (LINE_REACH if way == POLAR else 2.0 * LINE_REACH):
        gain = LINE_GAIN * k
        if gain * dt > LINE_STEP_FRACTION * (1.0 + 1e-9):  # (the defaults' 0.3, within rounding, stays as it is)
            gain = LINE_STEP_FRACTION / dt
        speed = 0.5 * gain * LINE_LOOKAHEAD  # the shuttle's: the pursuit at half the heading loop's rate
        ahead = dx * math.cos(psig) + dy * math.sin(psig)
        side = -dx * math.sin(psig) + dy * math.cos(psig)
        if abs(side) < (near if way == ON_LINE else 0.5 * near):
            way = ON_LINE
            err = wrap(psig - psi)
            along = dx * math.cos(psi) + dy * math.sin(psi)
            # drive only while that keeps it on the line: a drive of `along` at a heading err off the line
            # also moves it along sin(err) sideways
            u1 = gain * along if abs(err) < 0.5 and abs(side) + abs(along * math.sin(err)) < near else 0.0
        else:
            lean = math.atan(side / LINE_LOOKAHEAD)  # the pursuit heading off the line, forwards
            if way == POLAR or way == ON_LINE:
                way = _shuttle_way(ahead, side, lean, psig - psi, near, speed, w_max)
            err = wrap(psig + way * lean - psi)
            u1 = way * speed if abs(err) < 0.5 else 0.0
        u2 = gain * err
    else:
        way = POLAR
        a = wrap(math.atan2(dy, dx) - psi)
        sense = 1.0
        if abs(a) > 0.5 * math.pi:
            a = wrap(a + math.pi)
            sense = -1.0
        b = wrap(psig - psi - a)
        u1 = sense * k * rho * math.cos(a)
        u2 = 3.0 * k * a - k * b
    scale = min(1.0, v_max / abs(u1) if u1 != 0.0 else 1.0, w_max / abs(u2) if u2 != 0.0 else 1.0)
    return scale * u1, scale * u2, way
