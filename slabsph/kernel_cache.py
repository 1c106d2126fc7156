"""Numba's on-disk cache, kept in step with the package's sources.

Numba checks a cached kernel against the modification time of its own source file only. A
kernel that calls kernels of other modules (``ion_rates`` calls those of
:mod:`slabsph.physics.ambipolar` and :mod:`slabsph.neighbours`, the closing pass
:func:`slabsph.physics.hydro.switched_alpha`) has their machine code compiled into its cache
entry, so after an edit of a callee, or a ``git pull`` that changes one, the cached caller
goes on running the callee's old code, silently. (Found on 2026-12-23: timings of edited
ion kernels taken inside ``ion_rates`` were of the old code.)

So every cache directory the package's kernels use holds a stamp, the digest of all the
package's sources and of the Numba version (:func:`source_digest`). On import, a directory
whose stamp differs loses its cached kernels (:func:`drop_stale_caches`), and everything
compiles afresh once. Nothing is compiled at import, so this runs before any cache entry is
read.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numba
from numba.core.registry import CPUDispatcher

#: The stamp's file name in each cache directory.
STAMP = "slabsph-sources.sha256"
#: The package's own directory.
PACKAGE_DIR = Path(__file__).resolve().parent


def source_digest(package_dir: Path = PACKAGE_DIR) -> str:
    """SHA-256 of the Numba version and of every ``.py`` file under ``package_dir`` (paths
    and contents, in sorted order)."""
    digest = hashlib.sha256(numba.__version__.encode())
    for path in sorted(package_dir.rglob("*.py")):
        digest.update(path.relative_to(package_dir).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def kernel_cache_dirs(package: str = "slabsph") -> set[Path]:
    """The cache directories of the cached kernels of the imported modules of ``package``."""
    dirs = set()
    for name, module in list(sys.modules.items()):
        if module is None or not (name == package or name.startswith(package + ".")):
            continue
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher):
                cache = getattr(value, "_cache", None)
                path = getattr(cache, "_cache_path", None)
                if path:
                    dirs.add(Path(path))
    return dirs


def drop_stale_caches(dirs, digest: str) -> list[Path]:
    """Remove the cached kernels (``*.nbi``, ``*.nbc``) of each directory in ``dirs`` whose
    stamp is not ``digest``, and stamp it; returns the files removed. A directory that
    cannot be written is left as it is (Numba then caches elsewhere or not at all)."""
    removed = []
    for directory in sorted(dirs):
        stamp = directory / STAMP
        try:
            if stamp.read_text() == digest:
                continue
        except OSError:
            pass                           # no stamp yet: the cache predates this check
        try:
            for pattern in ("*.nbi", "*.nbc"):
                for path in directory.glob(pattern):
                    path.unlink(missing_ok=True)
                    removed.append(path)
            directory.mkdir(parents=True, exist_ok=True)
            stamp.write_text(digest)
        except OSError:
            continue
    return removed


def refresh(package: str = "slabsph") -> list[Path]:
    """:func:`drop_stale_caches` for the kernels of ``package`` against its sources."""
    return drop_stale_caches(kernel_cache_dirs(package), source_digest())
