"""How often lost messages make a UGV count a working one as gone (docs/design.md, "Failures").

A receiver counts a sender gone when it has heard nothing from it for network.ugv_timeout_s (brain.inbox.heard).
A sender that works sends a status message every control step, so a working sender is counted gone only when
every message it sent within the timeout is lost or still on its way. With the model of network.links (each
message lost with probability p, delivered at its send time + delay + a uniform draw in [0, jitter), seen at
the first control step after it), the chance of that at one step is

    q = prod over ages a = 0 .. A of (p + (1 - p) P(delay + jitter U > a dt)),   A = floor(timeout / dt),

and the sender goes from counted to gone at a step when, besides, the message of age A one step earlier had
arrived (the only message that can leave the window): rate (1 - p) P(delay + jitter U <= A dt) q per step.
Each such onset makes the receiver count one UGV fewer until the next message arrives; its team count then
differs from the others', and the formation waits (brain.inbox.parked_in_team). At 100 Hz a 1 s timeout spans
a hundred messages and q is negligible at any loss below 0.7; at 10 Hz it spans ten, and at a loss of 0.5
working UGVs are counted gone several times a second in a team of twenty.
"""

import math

_EPS = 1e-9  # the same slack as the engine's comparisons of times (network.links, brain.inbox)


def _late(age_s: float, delay: float, jitter: float) -> float:
    """P(delay + jitter U > age_s): a message sent age_s ago, not lost, has not arrived yet."""
    if jitter == 0.0:
        return 1.0 if delay > age_s + _EPS else 0.0
    return min(1.0, max(0.0, (delay + jitter - age_s - _EPS) / jitter))


def false_gone_rate(dt: float, timeout: float, delay: float, jitter: float, loss: float) -> float:
    """Expected number of times per second that one receiver starts to count one working sender in range as
    gone (module docstring): control step dt, timeout, link delay and jitter in seconds, loss a probability."""
    n_ages = int(math.floor(timeout / dt + _EPS)) + 1
    q = 1.0
    for a in range(n_ages):
        q *= loss + (1.0 - loss) * _late(a * dt, delay, jitter)
        if q == 0.0:
            return 0.0
    return (1.0 - loss) * (1.0 - _late((n_ages - 1) * dt, delay, jitter)) * q / dt


def timeout_for(dt: float, delay: float, jitter: float, loss: float, n_links: int, duration: float) -> float:
    """The shortest timeout, a whole number of control steps and at most duration, at which n_links links
    together are expected to count a working sender gone less than once in duration seconds. It starts past
    the longest delivery, the least timeout a scenario may have (below it a sender is never heard)."""
    steps = int(math.ceil((delay + jitter) / dt - _EPS)) + 1
    while steps * dt < duration and n_links * duration * false_gone_rate(dt, steps * dt, delay, jitter, loss) >= 1:
        steps += 1
    return round(steps * dt, 9)
