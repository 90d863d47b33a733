"""The compiled kernels: one decorator for all of them, and where numba keeps them (a folder named by a
hash of this package's source).

Numba's own cache checks only the file that defines each kernel, so editing a law in one module could
leave a stale compiled caller in another. Keying the cache folder on the source files means any edit
recompiles everything that depends on it. Front-end modules that no kernel reads are left out of the key
(a new module is in it until listed here: the safe side); so is deploy/, which defines no kernel.
AIRGROUND_CACHE_DIR moves the cache; NUMBA_CACHE_DIR wins.

What a kernel writes costs compile time as well as run time: every first run compiles what it calls. Two
numba conveniences cost seconds each and are kept out of the kernels (tests/test_cli.py reads the kernels'
source for both, as far as the source shows them):
- np.sort and np.argsort compile a sort of their own for each dtype and kind: the kernels sort with
  coordination.index.merge_sort;
- an array assigned into an array (a[:] = b, a[i] = b[j] of rows) compiles numba's shape checks with their
  error messages: kernels copy element by element.
With both kept out, a cold paper-3 run compiled in 55 s instead of 81 s (docs/design.md, "Engine").
"""

import hashlib
import os
from pathlib import Path

FRONT_END = {"__init__.py", "__main__.py", "cli.py", "check.py", "metrics.py", "scenario.py", "sweep.py", "swarm.py",
             "sim/io.py", "env/__init__.py", "env/core.py", "env/expert.py", "env/formation.py", "env/parallel.py",
             "env/render.py", "env/views.py", "lazy.py", "values.py"}


def configure() -> None:
    # OpenMP threads spin a short while between parallel steps, then sleep: spinning forever (the default)
    # is fastest on an idle machine but collapses to a crawl when another process shares the cores.
    os.environ.setdefault("GOMP_SPINCOUNT", "20000")
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    package = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package).as_posix()
        if rel in FRONT_END or rel.startswith(("report/", "deploy/")):
            continue
        digest.update(str(path.relative_to(package)).encode())
        digest.update(path.read_bytes())
    base = os.environ.get("AIRGROUND_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "airground")
    import numba

    numba.config.CACHE_DIR = os.path.join(base, "numba-" + digest.hexdigest()[:16])


def cache_is_warm(kernels=None) -> bool:
    """Whether numba will load the kernels from its cache rather than compile them (the first run after
    installing, editing or checking out the source compiles).

    kernels: numba dispatchers, by default every kernel in the engine's namespace that is compiled on its
    own and that every run calls (not those of one way to decide alone: engine.DECIDE_PATH_KERNELS). Each is
    warm when the cache folder of this source hash holds its index for this
    source folder (numba keeps one per folder: a second checkout has none), the index's stamp matches its
    source file (an edit makes it stale) and it has an entry for this code on this CPU: numba's own test,
    without loading anything."""
    import numba
    from numba.core.dispatcher import Dispatcher

    if kernels is None:
        from .sim import engine

        # A kernel inlined into its callers (inline="always") is never compiled, nor cached, on its own.
        kernels = [v for name, v in vars(engine).items() if isinstance(v, Dispatcher)
                   and v.targetoptions.get("inline", "never") == "never" and name not in engine.DECIDE_PATH_KERNELS]
    try:
        for d in kernels:
            cache = d._cache
            index = cache._cache_file._load_index()  # {} when missing or stale
            codegen = d.targetctx.codegen()
            if not any(cache._index_key(key[0], codegen) == key for key in index):
                return False
        return True
    except (AttributeError, TypeError):  # numba's cache internals moved: any index file at all
        folder = Path(numba.config.CACHE_DIR or "")
        return folder.is_dir() and any(folder.rglob("*.nbi"))


def kernel(fn=None, *, allocates=False, uncounted=False, **options):
    """numba.njit with this project's settings: cached, and the numpy error model (a division by zero
    gives inf or NaN, which the engine reports as a diverged run, instead of raising in a compiled loop).

    uncounted: compiled without numba's reference counting, and so is every kernel it calls that is not
    marked allocates (a callee inherits the setting). For the engine's loop (run_steps) and the loops that
    run for every UGV at every step, where counting the references of the arrays each call is passed (every
    member of a tuple of arrays) cost more than the work itself: half of a swarm's step (docs/design.md,
    "Engine"). Such a kernel must make no array, nor may any kernel it calls unless that one is marked
    allocates; and none of them may return an array, since a counted caller of the same compiled callee
    would release a reference it was never given (a tuple of arrays rebuilt and returned, tried for the
    learning environment's observations, freed arrays still in use).
    allocates: the kernel makes arrays (np.empty, np.zeros, ...), views of them (a.reshape) or returns
    arrays, so it keeps the counting even when an uncounted kernel calls it; every kernel that makes one
    says so (tests/test_cli.py reads the source)."""
    import numba

    if allocates and uncounted:
        raise ValueError("a kernel that allocates cannot be uncounted")
    if allocates or uncounted:
        options["_nrt"] = allocates
    settings = {"cache": True, "error_model": "numpy", **options}
    if fn is None:
        return lambda f: numba.njit(**settings)(f)
    return numba.njit(**settings)(fn)


# Before any kernel is defined: every module that defines one imports this one first.
configure()
