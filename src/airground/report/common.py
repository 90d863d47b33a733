"""Small helpers shared by the log writers: optional imports and orientations as quaternions."""

import importlib

import numpy as np


def require(module: str, feature: str):
    """Import an optional module, or raise ImportError telling how to install the `logs` extra."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(f"{feature} needs the optional package {module.split('.')[0]!r}; install it with: "
                          f"pip install 'airground[logs]'") from None


def quaternion_zyx(phi, theta, psi) -> np.ndarray:
    """Quaternions (K, 4) [x, y, z, w] of Z-Y-X Euler angles (K,) rad: yaw psi, then pitch theta, roll phi."""
    phi, theta, psi = (0.5 * np.asarray(a, dtype=float) for a in (phi, theta, psi))
    cr, sr, cp, sp, cy, sy = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy], axis=-1)
