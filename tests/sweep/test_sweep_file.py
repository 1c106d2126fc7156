"""Sweep files (issue 8): parsing, expansion (grid / zip, linspace / logspace), member names,
validation errors that name the key, executor options, resume bookkeeping. No runs here."""

from __future__ import annotations

import json
import os
import re
import sys

import numpy as np
import pytest

import slabsph
from slabsph import sweep as sweeps
from slabsph.output import write_resolved_config
from tests.helpers.runs import CONFIGS

from .common import BASE, EXIT_USER_ERROR, TINY_SET, run_cli, write_sweep

#: Member names may only hold these characters (no separators, quotes, spaces).
SAFE_NAME = re.compile(r"^[A-Za-z0-9._+=,~-]+$")


def load(tmp_path, vary, **kw):
    return sweeps.load_sweep(write_sweep(tmp_path / "s.toml", vary, **kw), tmp_path / "out")


# --------------------------------------------------------------------------------------
# expansion and names
# --------------------------------------------------------------------------------------

def test_grid_is_every_combination_first_key_slowest(tmp_path):
    sw = load(tmp_path, {"slab.alpha0": [0.5, 1.0], "slab.T0": [30.0, 50.0, 70.0]})
    assert sw.keys == ("slab.alpha0", "slab.T0") and sw.mode == "grid"
    assert [tuple(m.params.values()) for m in sw.members] == [
        (0.5, 30.0), (0.5, 50.0), (0.5, 70.0), (1.0, 30.0), (1.0, 50.0), (1.0, 70.0)]
    assert [m.index for m in sw.members] == list(range(6))
    assert [m.name for m in sw.members][:2] == ["alpha0=0.5_T0=30", "alpha0=0.5_T0=50"]


def test_zip_pairs_the_lists(tmp_path):
    sw = load(tmp_path, {"slab.alpha0": [0.5, 1.0, 2.0], "slab.T0": [30.0, 50.0, 70.0]}, mode="zip")
    assert [tuple(m.params.values()) for m in sw.members] == [(0.5, 30.0), (1.0, 50.0), (2.0, 70.0)]


def test_linspace_and_logspace_tables(tmp_path):
    sw = load(tmp_path, {"slab.T0": "{linspace = [30.0, 70.0, 5]}",
                         "ambipolar.gamma_ad": "{logspace = [1e9, 1e11, 3]}"})
    t0 = sorted({m.params["slab.T0"] for m in sw.members})
    gad = sorted({m.params["ambipolar.gamma_ad"] for m in sw.members})
    assert t0 == [30.0, 40.0, 50.0, 60.0, 70.0]
    assert np.allclose(gad, [1e9, 1e10, 1e11], rtol=1e-14) and gad[0] == 1e9 and gad[-1] == 1e11
    assert len(sw.members) == 15


def test_dotted_quoted_keys_and_subtables_are_the_same(tmp_path, monkeypatch):
    path = tmp_path / "s.toml"
    path.write_text(f'[sweep]\nbase = "{BASE}"\n\n[set]\nparticles.n_neutral = 60\n'
                    f'"particles.n_ion" = 60\n\n[vary]\nslab.alpha0 = [1.0, 2.0]\n'
                    f'[vary.cooling]\ngamma_cr = {{linspace = [1e-3, 2e-3, 2]}}\n')
    monkeypatch.chdir(tmp_path)
    sw = sweeps.load_sweep(path)
    assert sw.fixed == {"particles.n_neutral": 60, "particles.n_ion": 60}
    assert sw.keys == ("slab.alpha0", "cooling.gamma_cr") and len(sw.members) == 4
    assert sw.outdir == tmp_path / "output" / "s"       # default: output/<sweep file stem>


def test_integer_keys_get_integers_from_linspace(tmp_path):
    sw = load(tmp_path, {"particles.n_neutral": "{linspace = [100, 300, 3]}"}, fixed={})
    values = [m.params["particles.n_neutral"] for m in sw.members]
    assert values == [100, 200, 300] and all(type(v) is int for v in values)
    assert [m.name for m in sw.members] == ["n_neutral=100", "n_neutral=200", "n_neutral=300"]


def test_names_are_safe_deterministic_and_unique(tmp_path):
    vary = {"slab.alpha0": [0.5, 1.0, 2.5e-3], "cooling.gamma_cr": "{logspace = [1e-4, 1e-2, 3]}",
            "viscosity.switch": ["cullen_dehnen", "constant"]}
    a = [m.name for m in load(tmp_path, vary).members]
    b = [m.name for m in load(tmp_path, vary).members]
    assert a == b and len(set(a)) == len(a) == 18
    assert all(SAFE_NAME.match(n) for n in a), a
    assert "alpha0=0.0025_gamma_cr=0.001_switch=constant" in a


def test_values_alike_at_6_digits_are_named_exactly():
    names = sweeps.member_names(("slab.T0",), [(50.0000001,), (50.0000002,)])
    assert names == ["T0=50.0000001", "T0=50.0000002"]


def test_same_short_key_in_two_sections_is_named_with_its_section():
    names = sweeps.member_names(("viscosity.softening", "ambipolar.softening"), [(0.01, 0.02)])
    assert names == ["viscosity.softening=0.01_ambipolar.softening=0.02"]


def test_unsafe_and_long_values_are_sanitised_and_shortened():
    names = sweeps.member_names(("run.integrator",), [("a b/c",), ("a_b_c",)])
    assert all(SAFE_NAME.match(n) for n in names) and len(set(names)) == 2, names
    long = sweeps.member_names(("output.times",), [(list(np.linspace(0, 1, 60)),)])[0]
    assert len(long) <= sweeps.MAX_NAME and SAFE_NAME.match(long), long


def test_member_config_is_base_plus_set_plus_values(tmp_path):
    sw = load(tmp_path, {"slab.alpha0": [0.5, 2.0]})
    member = sw.members[1]
    cfg = sw.resolve(member)
    base = slabsph.load_config(BASE)
    assert cfg.problem.alpha0 == 2.0 and cfg.problem.T0 == base.problem.T0
    assert cfg.particles.n_neutral == TINY_SET["particles.n_neutral"]
    assert list(cfg.output.times) == TINY_SET["output.times"]
    assert cfg.output.dir == str(tmp_path / "out" / "alpha0=2")
    assert cfg.cooling.model == base.cooling.model == "seed"


def test_base_is_relative_to_the_sweep_file(tmp_path):
    sw = sweeps.load_sweep(CONFIGS / "sweep_alpha0.toml", tmp_path / "x")
    assert sw.base == (CONFIGS / "seed_paper.toml").resolve() or sw.base.samefile(CONFIGS / "seed_paper.toml")
    assert len(sw.members) == 9 and sw.keys == ("slab.alpha0", "slab.T0")
    for m in sw.members:
        sw.resolve(m)                   # every member of the example is a valid run


# --------------------------------------------------------------------------------------
# validation: one-line errors naming the file and the key
# --------------------------------------------------------------------------------------

BAD_VARY = [
    ({"slab.alpha": [1.0]}, "[vary] slab.alpha", "did you mean 'alpha0'"),
    ({"slob.alpha0": [1.0]}, "[vary] slob.alpha0", "did you mean 'slab'"),
    ({"sod.left": [[1.0, 0.0, 1.0]]}, "[vary] sod.left", "problem 'slab'"),
    ({"output.dir": ["a", "b"]}, "[vary] output.dir", "output directory"),
    ({"run.problem": ["slab", "sod"]}, "[vary] run.problem", "one problem"),
    ({"slab.alpha0": []}, "[vary] slab.alpha0", "at least one value"),
    ({"slab.alpha0": 1.0}, "[vary] slab.alpha0", "belongs in [set]"),
    ({"slab.T0": "{linspce = [1, 2, 3]}"}, "[vary] slab.T0", "did you mean 'linspace'"),
    ({"slab.T0": "{linspace = [1, 2]}"}, "[vary] slab.T0", "[start, stop, count]"),
    ({"slab.T0": "{linspace = [1, 2, 0]}"}, "[vary] slab.T0", "count must be a whole number"),
    ({"slab.T0": "{logspace = [0, 2, 3]}"}, "[vary] slab.T0", "must be > 0"),
    ({"slab.alpha0": [1.0, 2.0], "slab.T0": [30.0]}, "[vary]", "equal length"),
    ({"slab.alpha0": [1.0, 1.0]}, "[vary]", "same values"),
    ({"particles.n_neutral": [100]}, "[vary] particles.n_neutral", "also in [set]"),
]


@pytest.mark.parametrize("vary,where,fragment", BAD_VARY, ids=[b[2] for b in BAD_VARY])
def test_bad_vary_is_a_sweep_error_naming_the_key(tmp_path, vary, where, fragment):
    mode = "zip" if fragment == "equal length" else "grid"
    with pytest.raises(sweeps.SweepError) as err:
        load(tmp_path, vary, mode=mode)
    msg = str(err.value)
    assert isinstance(err.value, slabsph.ConfigError) and "\n" not in msg
    assert msg.startswith(str(tmp_path / "s.toml")) and where in msg and fragment in msg, msg


BAD_FILES = [
    ('[sweep]\nbase = "{base}"\nmode = "grids"\n[vary]\n"slab.alpha0" = [1.0]\n',
     "[sweep] mode", "did you mean 'grid'"),
    ('[sweep]\nbase = "nope.toml"\n[vary]\n"slab.alpha0" = [1.0]\n', "[sweep] base", "no such config file"),
    ('[sweep]\nmode = "grid"\n[vary]\n"slab.alpha0" = [1.0]\n', "[sweep] base", "required"),
    ('[sweep]\nbase = "{base}"\nbsae = 1\n[vary]\n"slab.alpha0" = [1.0]\n', "[sweep] bsae", "unknown key"),
    ('[sweep]\nbase = "{base}"\n[vray]\n"slab.alpha0" = [1.0]\n', "[vray]", "did you mean 'vary'"),
    ('[sweep]\nbase = "{base}"\n', "[vary]", "no parameters to vary"),
    ('[sweep]\nbase = "{base}"\n[set]\n"particles.n_neutral" = "many"\n[vary]\n"slab.alpha0" = [1.0]\n',
     "[set] particles.n_neutral", "expected an integer"),
    ('[sweep]\nbase = "{base}"\n[set]\n"particles.n_neutral" = 1\n[vary]\n"slab.alpha0" = [1.0]\n',
     "[set] particles.n_neutral", "out of range"),
    ('[sweep]\nbase = "{base}"\n[set]\n"output.dir" = "x"\n[vary]\n"slab.alpha0" = [1.0]\n',
     "[set] output.dir", "output directory"),
    ('[run]\nt_end = 1.0\n', "[sweep]", "looks like a run config"),
    ('[sweep\n', "", "malformed TOML"),
]


@pytest.mark.parametrize("text,where,fragment", BAD_FILES, ids=[b[2] for b in BAD_FILES])
def test_bad_sweep_file_is_a_sweep_error(tmp_path, text, where, fragment):
    path = tmp_path / "s.toml"
    path.write_text(text.replace("{base}", str(BASE)))
    with pytest.raises(sweeps.SweepError) as err:
        sweeps.load_sweep(path)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(str(path)) and where in msg and fragment in msg, msg


def test_missing_sweep_file(tmp_path):
    with pytest.raises(sweeps.SweepError, match="no such sweep file"):
        sweeps.load_sweep(tmp_path / "nothing.toml")


def test_cli_reports_a_bad_sweep_file_in_one_line_with_status_2(tmp_path):
    path = write_sweep(tmp_path / "s.toml", {"slab.alpah0": [1.0, 2.0]})
    proc = run_cli("sweep", path, "-o", tmp_path / "out", cwd=tmp_path)
    assert proc.returncode == EXIT_USER_ERROR, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("slabsph: error: ") and "Traceback" not in proc.stderr
    assert "[vary] slab.alpah0" in lines[0] and "did you mean 'alpha0'" in lines[0]
    assert not (tmp_path / "out").exists()


def test_dry_run_lists_members_and_writes_nothing(tmp_path):
    path = write_sweep(tmp_path / "s.toml", {"slab.alpha0": [1.0, -1.0], "slab.T0": [30.0]})
    proc = run_cli("sweep", path, "-o", tmp_path / "out", "--dry-run", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "2 members (grid of slab.alpha0 x slab.T0)" in proc.stdout
    assert "alpha0=1_T0=30  to run" in proc.stdout
    assert "alpha0=-1_T0=30" in proc.stdout and "ConfigError" in proc.stdout and "out of range" in proc.stdout
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------------------
# executors
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs,fragment", [
    ({"kind": "processes", "scheduler": "tcp://127.0.0.1:8786"}, "need --executor dask"),
    ({"kind": "dask", "scheduler": "tcp://a:1", "scheduler_file": "f.json"}, "exclude each other"),
    ({"kind": "dask", "scheduler": "tcp://127.0.0.1:8786", "workers": 2}, "sizes a local cluster"),
    ({"kind": "threads"}, "expected 'dask' or 'processes'"),
])
def test_executor_option_errors(kwargs, fragment):
    with pytest.raises(sweeps.SweepError, match=re.escape(fragment)):
        sweeps.executor_options(**kwargs)


def test_scheduler_address_from_the_environment(monkeypatch):
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:9999")
    assert sweeps.executor_options("dask")["scheduler"] == "tcp://127.0.0.1:9999"
    assert sweeps.executor_options("processes")["scheduler"] is None


def test_without_dask_the_message_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)     # import distributed -> ImportError
    with pytest.raises(sweeps.SweepError) as err:
        sweeps.executor_options("dask")
    assert "pip install 'slabsph[sweep]'" in str(err.value) and "--executor processes" in str(err.value)
    assert sweeps.executor_options("processes")["kind"] == "processes"


# --------------------------------------------------------------------------------------
# resume bookkeeping (no runs: the member directories are made by hand)
# --------------------------------------------------------------------------------------

def fake_done(sw, member, cfg=None):
    mdir = sw.member_dir(member)
    mdir.mkdir(parents=True)
    write_resolved_config(cfg or sw.resolve(member), mdir)
    (mdir / sweeps.COMPLETION_NAME).write_text(json.dumps({"status": "done", "wall_s": 1.5}))
    return mdir


def test_plan_skips_finished_members_and_fails_invalid_ones(tmp_path):
    sw = load(tmp_path, {"slab.alpha0": [0.5, -1.0, 2.0]})
    fake_done(sw, sw.members[0])
    entries, tasks = sweeps.plan(sw)
    assert [e["status"] for e in entries] == ["done", "failed", "pending"]
    assert entries[0]["wall_s"] == 1.5
    assert entries[1]["error"]["type"] == "ConfigError"
    assert "[slab] alpha0" in entries[1]["error"]["message"] and "out of range" in entries[1]["error"]["message"]
    assert [t["name"] for t in tasks] == ["alpha0=2"]
    assert tasks[0]["config"]["output"]["dir"] == str(sw.member_dir(sw.members[2]))


def test_a_member_finished_with_another_config_is_an_error(tmp_path):
    sw = load(tmp_path, {"slab.alpha0": [0.5, 2.0]})
    other = sw.resolve(sw.members[0]).replace(slab={"T0": 35.0})
    mdir = fake_done(sw, sw.members[0], other)
    with pytest.raises(sweeps.SweepError) as err:
        sweeps.plan(sw)
    assert str(mdir) in str(err.value) and "[slab] T0 = 35.0 there, 50.0 now" in str(err.value)


def test_incomplete_member_is_not_done(tmp_path):
    sw = load(tmp_path, {"slab.alpha0": [0.5]})
    mdir = fake_done(sw, sw.members[0])
    (mdir / "config_resolved.toml").unlink()           # a completion file alone is not enough
    assert sweeps.read_completion(mdir) is None
    (mdir / sweeps.COMPLETION_NAME).write_text("{trunc")
    assert sweeps.read_completion(mdir) is None


def test_lock_refuses_a_live_sweep_and_takes_over_a_dead_one(tmp_path):
    lock = tmp_path / sweeps.LOCK_NAME
    lock.write_text(json.dumps({"host": sweeps.socket.gethostname(), "pid": os.getppid()}))
    with pytest.raises(sweeps.SweepError, match="another slabsph sweep"):
        with sweeps._Lock(tmp_path):
            pass
    dead = 2**22 + 12345                                # above the default pid_max: no such process
    lock.write_text(json.dumps({"host": sweeps.socket.gethostname(), "pid": dead}))
    with sweeps._Lock(tmp_path):
        assert json.loads(lock.read_text())["pid"] == os.getpid()
    assert not lock.exists()
