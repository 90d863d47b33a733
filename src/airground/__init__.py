"""airground: coordinated motion of UGVs and a quadrotor UAV (Ulun and Unel).

The public names are imported on first use, so that `import airground` (and the command's first moments,
airground.__main__) stays light: numba and the kernels load only when a name that needs them is asked for.
"""

__version__ = "0.1.0"

from .lazy import exports

# name -> the module that defines it
_PUBLIC = {"Scenario": "scenario", "ScenarioError": "scenario", "load_scenario": "scenario",
           "simulate": "sim.engine", "SimResult": "sim.result", "Status": "sim.result"}
__all__ = list(_PUBLIC)
__getattr__ = exports(__name__, _PUBLIC)


def __dir__():
    return sorted([*globals(), *_PUBLIC])
