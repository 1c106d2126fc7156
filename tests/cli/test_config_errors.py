"""User errors in a run configuration, through the real ``slabsph run`` command (SPEC section 8).

Every bad input must end the process with exit status 2 and exactly one line on stderr,
``slabsph: error: ...``, that names the offending key (or the file), with no traceback,
and nothing may be written to the output directory. Each case starts from a small valid
sod configuration (``VALID_SOD``) and changes one thing.
"""

import subprocess
import sys

import pytest

#: Exit status of a user error (slabsph.cli.EXIT_USER_ERROR).
EXIT_USER_ERROR = 2
#: Generous: one subprocess start (imports numba) takes 1-2 s.
SUBPROCESS_TIMEOUT_S = 300

#: A small, fast, valid sod run; ``{outdir}`` is filled in per test (a TOML literal string).
VALID_SOD = """\
[run]
problem = "sod"
t_end = 0.01

[output]
dir = '{outdir}'
times = [0.0, 0.01]

[particles]
n_neutral = 60

[boundary]
kind = "reflect"
"""


def run_cli(args, cwd):
    return subprocess.run([sys.executable, "-m", "slabsph.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S)


def assert_one_line_user_error(proc, *fragments):
    """Exit 2, one non-empty stderr line naming every fragment, no traceback, no stdout."""
    assert "Traceback" not in proc.stdout + proc.stderr, proc.stderr
    assert proc.returncode == EXIT_USER_ERROR, (proc.returncode, proc.stderr)
    lines = proc.stderr.rstrip("\n").split("\n")
    assert len(lines) == 1 and lines[0].strip(), f"expected one error line, got:\n{proc.stderr}"
    line = lines[0]
    assert line.startswith("slabsph: error: "), line
    for frag in fragments:
        assert frag in line, f"{frag!r} not in error line {line!r}"
    assert proc.stdout == "", proc.stdout
    return line


def edit(text, old, new):
    assert text.count(old) == 1, f"test bug: {old!r} must occur exactly once in the base config"
    return text.replace(old, new)


# Each case: id, edits [(old, new)] of VALID_SOD, text appended, extra CLI args,
# fragments the error line must contain ({cfg} and {blocker} are filled in).
CASES = [
    ("unknown-key-near-miss", [("t_end = 0.01", "t_end = 0.01\nt_ned = 0.01")], "", [],
     ["[run] t_ned", "unknown key", "did you mean 't_end'"]),
    ("misspelt-section", [("[particles]", "[partcles]")], "", [],
     ["[partcles]", "unknown section", "did you mean 'particles'"]),
    ("wrong-type-int", [("n_neutral = 60", 'n_neutral = "many"')], "", [],
     ["[particles] n_neutral", "expected an integer", "'many'"]),
    ("wrong-type-float", [("t_end = 0.01", 't_end = "soon"')], "", [],
     ["[run] t_end", "expected a number"]),
    ("negative-particle-number", [("n_neutral = 60", "n_neutral = -5")], "", [],
     ["[particles] n_neutral", "out of range"]),
    ("negative-t_end", [("t_end = 0.01", "t_end = -1.0")], "", [],
     ["[run] t_end", "out of range"]),
    ("times-out-of-order", [("times = [0.0, 0.01]", "times = [0.01, 0.0]")], "", [],
     ["[output] times", "strictly increasing"]),
    ("times-repeated", [("times = [0.0, 0.01]", "times = [0.0, 0.0, 0.01]")], "", [],
     ["[output] times", "strictly increasing"]),
    ("time-beyond-t_end", [("times = [0.0, 0.01]", "times = [0.0, 0.02]")], "", [],
     ["[output] times", "t_end"]),
    ("negative-output-time", [("times = [0.0, 0.01]", "times = [-0.01, 0.01]")], "", [],
     ["[output] times"]),
    ("malformed-toml", [("times = [0.0, 0.01]", "times = [0.0, 0.01")], "", [],
     ["{cfg}", "malformed TOML"]),
    ("missing-config-file", None, "", [], ["{cfg}", "no such config file"]),
    ("output-dir-below-a-regular-file", [("dir = '{outdir}'", "dir = '{blocker}/out'")], "", [],
     ["{blocker}/out", "cannot write"]),
    ("problem-section-of-other-problem", [], "\n[soundwave]\nrho0 = 1.0\n", [],
     ["[soundwave]", "problem = 'sod'"]),
    ("soundwave-with-reflecting-boundary", [('problem = "sod"', 'problem = "soundwave"')], "", [],
     ["[boundary] kind", "periodic"]),
    ("zmax-not-above-zmin", [('kind = "reflect"', 'kind = "reflect"\nzmin = 0.5\nzmax = 0.5')], "", [],
     ["[boundary] zmax"]),
    ("choice-typo", [("t_end = 0.01", 't_end = 0.01\nintegrator = "leapfrg"')], "", [],
     ["[run] integrator", "'leapfrg'", "did you mean 'leapfrog'"]),
    ("nan-float", [("t_end = 0.01", "t_end = nan")], "", [], ["[run] t_end", "NaN"]),
    ("nan-in-float-list", [("times = [0.0, 0.01]", "times = [0.0, nan]")], "", [],
     ["[output] times", "not a number"]),
    ("set-bad-syntax", [], "", ["--set", "runt_end=1"], ["--set", "runt_end=1", "section.key"]),
    ("set-without-value", [], "", ["--set", "run.t_end"], ["--set", "run.t_end", "section.key=value"]),
    ("set-unknown-key", [], "", ["--set", "run.t_ned=1"], ["[run] t_ned", "did you mean 't_end'"]),
    ("set-unknown-section", [], "", ["--set", "partcles.n_neutral=10"],
     ["[partcles]", "did you mean 'particles'"]),
    ("set-wrong-type", [], "", ["--set", "particles.n_neutral=many"],
     ["[particles] n_neutral", "'many'"]),
    ("set-nan", [], "", ["--set", "eos.gamma=nan"], ["[eos] gamma", "NaN"]),
]


@pytest.mark.parametrize("edits, append, args, fragments",
                         [pytest.param(*c[1:], id=c[0]) for c in CASES])
def test_bad_input_is_one_line_user_error(tmp_path, edits, append, args, fragments):
    outdir = tmp_path / "out"
    blocker = tmp_path / "afile"  # a regular file: nothing can be created below it
    blocker.write_text("not a directory\n")
    cfg = tmp_path / "run.toml"
    if edits is None:
        cfg = tmp_path / "no_such_config.toml"
    else:
        text = VALID_SOD
        for old, new in edits:
            text = edit(text, old, new)
        cfg.write_text((text + append).format(outdir=outdir, blocker=blocker))
    subs = {"cfg": str(cfg), "blocker": str(blocker)}
    proc = run_cli(["run", cfg, *args], cwd=tmp_path)
    assert_one_line_user_error(proc, *(f.format(**subs) if "{" in f else f for f in fragments))
    assert not outdir.exists(), "a rejected run must not create its output directory"


def test_valid_base_config_runs(tmp_path):
    """Control: the unmodified base config is valid, so each failure above is the edit's."""
    outdir = tmp_path / "out"
    cfg = tmp_path / "run.toml"
    cfg.write_text(VALID_SOD.format(outdir=outdir))
    proc = run_cli(["run", cfg, "--quiet"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (outdir / "snapshot_0001.h5").is_file()
