"""Small helpers shared by the log writers: optional imports and orientations as quaternions."""

import functools
import importlib
from pathlib import Path

import numpy as np

from ..sim.io import atomic_path


def require(module: str, feature: str):
    """Import an optional module, or raise ImportError telling how to install the `logs` extra."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(f"{feature} needs the optional package {module.split('.')[0]!r}; install it with: "
                          f"pip install 'airground[logs]'") from None


def whole_or_absent(write):
    """Decorator of a writer write(result, path, ...): it writes to a hidden temporary name beside path (same
    suffix) that is renamed to path at the end, so the file is whole or absent; returns path."""
    @functools.wraps(write)
    def wrapper(result, path, *args, **kwargs):
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        return atomic_path(path, lambda tmp: write(result, tmp, *args, **kwargs))
    return wrapper


def quaternion_zyx(phi, theta, psi) -> np.ndarray:
    """Quaternions (K, 4) [x, y, z, w] of Z-Y-X Euler angles (K,) rad: yaw psi, then pitch theta, roll phi."""
    phi, theta, psi = (0.5 * np.asarray(a, dtype=float) for a in (phi, theta, psi))
    cr, sr, cp, sp, cy, sy = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy], axis=-1)
