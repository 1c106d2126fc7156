"""The Numba cache follows the sources (:mod:`slabsph.kernel_cache`): a kernel whose callee
in another module changed is compiled afresh, not loaded with the callee's old code."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import slabsph
from slabsph import kernel_cache

# boundary._wrap_and_scan inlines arrays.range_max (another file): its widest support
_PROBE = """
import numpy as np
import slabsph.boundary as b
print(b._wrap_and_scan(np.linspace(0.0, 1.0, 50), False, 0.0, 1.0, (np.full(50, 0.25),))[1])
"""


def _probe(root: Path) -> float:
    env = dict(os.environ, PYTHONPATH=str(root))
    env.pop("NUMBA_CACHE_DIR", None)       # the in-tree cache, next to the copied sources
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, cwd=root, check=True,
                         capture_output=True, text=True).stdout
    return float(out.split()[-1])


def test_a_changed_callee_in_another_module_is_recompiled_into_its_caller(tmp_path):
    package = tmp_path / "slabsph"
    shutil.copytree(kernel_cache.PACKAGE_DIR, package,
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    assert _probe(tmp_path) == 0.25, "the copied package gives another widest support"
    assert _probe(tmp_path) == 0.25, "loaded from the cache, the same"
    arrays_py = package / "arrays.py"
    source = arrays_py.read_text()
    old = "    return np.nan if nan else vecmath.from_order_key(best)\n"
    assert source.count(old) == 1, "range_max changed: update this test's edit"
    arrays_py.write_text(source.replace(old, "    return 2.0 * (np.nan if nan else vecmath.from_order_key(best))\n"))
    got = _probe(tmp_path)          # (range_max runs twice: per chunk, then over the chunks)
    assert got == 1.0, (f"after range_max (arrays.py) changed, _wrap_and_scan (boundary.py) gave "
                        f"{got}: its cache entry still held the old callee")


def test_stale_directories_lose_their_kernels_and_are_stamped(tmp_path):
    fresh, stale, unstamped = (tmp_path / name for name in ("fresh", "stale", "unstamped"))
    for directory in (fresh, stale, unstamped):
        directory.mkdir()
        for name in ("m.f-1.py311.nbi", "m.f-1.py311.1.nbc", "m.cpython-311.pyc"):
            (directory / name).write_text("x")
    (fresh / kernel_cache.STAMP).write_text("abc")
    (stale / kernel_cache.STAMP).write_text("old")
    removed = kernel_cache.drop_stale_caches({fresh, stale, unstamped}, "abc")
    assert sorted(p.parent.name for p in removed) == ["stale", "stale", "unstamped", "unstamped"]
    for directory in (fresh, stale, unstamped):
        assert (directory / kernel_cache.STAMP).read_text() == "abc"
        assert (directory / "m.cpython-311.pyc").exists(), "only kernels are removed"
    assert len(list(fresh.glob("*.nb?"))) == 2, "a directory with the current stamp keeps its kernels"


def test_the_digest_covers_every_source_file(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "a.py").write_text("A = 1\n")
    (tmp_path / "sub" / "b.py").write_text("B = 1\n")
    before = kernel_cache.source_digest(tmp_path)
    (tmp_path / "sub" / "b.py").write_text("B = 2\n")
    assert kernel_cache.source_digest(tmp_path) != before


def test_importing_the_package_stamps_its_cache_directories():
    dirs = kernel_cache.kernel_cache_dirs()
    assert dirs, "no cached kernels found"
    digest = kernel_cache.source_digest()
    for directory in dirs:
        stamp = directory / kernel_cache.STAMP
        assert stamp.exists() and stamp.read_text() == digest, f"{directory} is not stamped"
    assert slabsph.kernel_cache is kernel_cache
