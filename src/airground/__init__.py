"""airground: coordinated motion of UGVs and a quadrotor UAV (Ulun and Unel)."""

from . import jit

jit.configure()

__version__ = "0.1.0"

from .scenario import Scenario, ScenarioError, load_scenario  # noqa: E402
from .sim.engine import simulate  # noqa: E402
from .sim.result import SimResult, Status  # noqa: E402

__all__ = ["Scenario", "ScenarioError", "load_scenario", "simulate", "SimResult", "Status"]
