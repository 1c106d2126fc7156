"""Shared pieces of the sweep tests: tiny members, the CLI as a subprocess, comparisons."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

from tests.helpers.runs import CONFIGS, REPO

BASE = CONFIGS / "seed_paper.toml"
#: Tiny members of the seed slab: ~0.3 s each (60 + 60 particles, a fifth of the paper's
#: time with three output times), so a sweep costs little more than its start-up.
TINY_SET = {"particles.n_neutral": 60, "particles.n_ion": 60, "run.t_end": 3.5,
            "output.times": [0.0, 1.75, 3.5]}
EXIT_USER_ERROR = 2
EXIT_MEMBER_FAILED = 1
SUBPROCESS_TIMEOUT_S = 240


def toml_literal(value) -> str:
    from slabsph.output import toml_value

    return toml_value(value)


def write_sweep(path: Path, vary: dict, fixed: dict | None = None, mode: str = "grid",
                base: Path = BASE, output: str | None = None) -> Path:
    """A sweep file with quoted dotted keys; ``vary`` values are written verbatim if str."""
    lines = ["[sweep]", f"base = {toml_literal(str(base))}", f"mode = {toml_literal(mode)}"]
    if output is not None:
        lines.append(f"output = {toml_literal(output)}")
    lines.append("\n[set]")
    for key, value in (TINY_SET if fixed is None else fixed).items():
        lines.append(f'"{key}" = {toml_literal(value)}')
    lines.append("\n[vary]")
    for key, value in vary.items():
        lines.append(f'"{key}" = {value if isinstance(value, str) else toml_literal(value)}')
    path.write_text("\n".join(lines) + "\n")
    return path


def cli_env(**extra) -> dict:
    env = dict(os.environ)
    env.pop("DASK_SCHEDULER_ADDRESS", None)
    env.update(extra)
    return env


def cli_command(*args) -> list:
    return [sys.executable, "-m", "slabsph.cli", *map(str, args)]


def run_cli(*args, cwd=None, env=None, timeout=SUBPROCESS_TIMEOUT_S):
    return subprocess.run(cli_command(*args), cwd=cwd or REPO, capture_output=True, text=True,
                          timeout=timeout, env=env or cli_env())


def read_manifest(outdir: Path) -> dict:
    with open(outdir / "manifest.json") as fh:
        return json.load(fh)


def snapshot_names(run_dir: Path) -> list:
    return sorted(p.name for p in run_dir.glob("snapshot_*.h5"))


def datasets(path: Path) -> dict:
    """Every particle dataset of a snapshot, or every dataset of another HDF5 file."""
    out = {}
    with h5py.File(path, "r") as fh:
        groups = [g for g in ("PartType0", "PartType1") if g in fh] or ["/"]
        for g in groups:
            def visit(name, obj, g=g):
                if isinstance(obj, h5py.Dataset):
                    out[f"{g}/{name}"] = obj[...]
            fh[g].visititems(visit)
    return out


def assert_runs_bitwise_equal(a: Path, b: Path) -> None:
    """Same snapshots (every particle array), same ti_map arrays, same .ev numbers."""
    names = snapshot_names(a)
    assert names and names == snapshot_names(b), (a, names, snapshot_names(b))
    for name in names + ["ti_map.h5"]:
        da, db = datasets(a / name), datasets(b / name)
        assert sorted(da) == sorted(db), f"{name}: datasets differ"
        for key in da:
            assert np.array_equal(da[key], db[key], equal_nan=da[key].dtype.kind == "f"), \
                f"{a.name}/{name}:{key} differs from {b}"
    ev_a = np.loadtxt(a / "timeseries.ev", ndmin=2)
    ev_b = np.loadtxt(b / "timeseries.ev", ndmin=2)
    assert np.array_equal(ev_a, ev_b), f"{a.name}: timeseries.ev differs"


def same_number(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def file_stats(run_dir: Path) -> dict:
    """(inode, mtime_ns, size) of every file of a run directory."""
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns, p.stat().st_size)
            for p in sorted(run_dir.iterdir()) if p.is_file()}
