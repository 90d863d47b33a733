"""Where numba keeps compiled kernels: a folder named by a hash of this package's source.

Numba's own cache checks only the file that defines each kernel, so editing a law in one module could
leave a stale compiled caller in another. Keying the cache folder on every source file means any edit
recompiles everything that depends on it. AIRGROUND_CACHE_DIR moves the cache; NUMBA_CACHE_DIR wins.
"""

import hashlib
import os
from pathlib import Path


def configure() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    package = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        digest.update(str(path.relative_to(package)).encode())
        digest.update(path.read_bytes())
    base = os.environ.get("AIRGROUND_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "airground")
    import numba

    numba.config.CACHE_DIR = os.path.join(base, "numba-" + digest.hexdigest()[:16])
