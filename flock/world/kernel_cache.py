"""Keep numba's on-disk kernel cache in step with the kernels' sources.

numba's cache (``cache=True``) checks only the file that defines a kernel. A kernel built from
helpers of another module (:mod:`flock.world.kernel_parts`), or from constants of
:mod:`flock.world.sim` and :mod:`flock.world.spaces`, would keep running its old compiled code
after those files change. So the kernel modules are hashed together: when the hash differs from
the one stamped beside the cache, the kernels' cache files are removed and compile again.
With ``NUMBA_CACHE_DIR`` set, numba keeps its cache elsewhere and this check does not apply.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_HERE = Path(__file__).resolve().parent
#: Every file whose contents a compiled kernel depends on.
SOURCES = ("kernel_parts.py", "kernels.py", "label_kernels.py", "learner_kernels.py", "sim.py", "spaces.py")
#: The modules that hold cached kernels.
KERNEL_MODULES = ("kernel_parts", "kernels", "label_kernels", "learner_kernels")
STAMP = "flock-kernels.sha256"


def sources_hash(folder: Path = _HERE) -> str:
    digest = hashlib.sha256()
    for name in SOURCES:
        digest.update(name.encode() + b"\0" + (folder / name).read_bytes() + b"\0")
    return digest.hexdigest()


def drop_stale_cache(folder: Path = _HERE) -> bool:
    """Remove the kernels' cache files when the sources changed since they were built; True if removed."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return False
    cache = folder / "__pycache__"
    stamp = cache / STAMP
    now = sources_hash(folder)
    try:
        if stamp.read_text().strip() == now:
            return False
    except OSError:
        pass
    removed = False
    for module in KERNEL_MODULES:
        for suffix in ("nbi", "nbc"):
            for path in cache.glob(f"{module}.*.{suffix}"):
                try:
                    path.unlink()
                    removed = True
                except FileNotFoundError:  # another process removed it first
                    pass
    try:
        cache.mkdir(exist_ok=True)
        tmp = cache / f"{STAMP}.{os.getpid()}.tmp"
        tmp.write_text(now + "\n")
        os.replace(tmp, stamp)
    except OSError:  # a read-only install: numba cannot cache there either
        pass
    return removed
