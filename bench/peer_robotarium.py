"""Peer: the Robotarium python simulator (PyPI robotarium-python-simulator, import rps), N <= 50 robots.

Its own arena (3.2 x 2 m, GRITSBot limits, time step 0.033 s) and its own tools, as in its examples:
robots start at ``generate_initial_conditions`` and drive to a circle of radius 0.8 m around the
arena's centre. One step: ``get_poses``, the CLF unicycle position controller, the unicycle barrier
certificate (a quadratic program over all pairs, solved by cvxopt), ``set_velocities`` and ``step``
(unicycle integration and its collision/boundary/actuator checks), with no figure and not in real time.
"""

MODULE = "rps"
DISTRIBUTION = "robotarium-python-simulator"
COMPUTES = ("Robotarium step: CLF unicycle position controller + unicycle barrier certificates (cvxopt QP "
            "over all pairs) + unicycle integration and its collision checks")
MAX_ROBOTS = 50  # the simulator refuses more


def make(n: int):
    """A headless Robotarium with n robots; returns a function making one step."""
    import numpy as np
    from rps.robotarium import Robotarium
    from rps.utilities.barrier_certificates import create_unicycle_barrier_certificate
    from rps.utilities.controllers import create_clf_unicycle_position_controller
    from rps.utilities.misc import generate_initial_conditions

    if n > MAX_ROBOTS:
        raise ValueError(f"the Robotarium simulator takes at most {MAX_ROBOTS} robots, got {n}")
    np.random.seed(0)  # rps draws its initial conditions from numpy's global generator
    initial = generate_initial_conditions(n, spacing=0.2, width=2.5, height=1.5)
    r = Robotarium(number_of_robots=n, show_figure=False, sim_in_real_time=False, initial_conditions=initial)
    controller = create_clf_unicycle_position_controller()
    barrier = create_unicycle_barrier_certificate()
    bearing = 2 * np.pi * np.arange(n) / n
    goals = 0.8 * np.vstack([np.cos(bearing), np.sin(bearing)])
    ids = np.arange(n)

    def step():
        x = r.get_poses()
        dxu = barrier(controller(x, goals), x)
        r.set_velocities(ids, dxu)
        r.step()

    return step
