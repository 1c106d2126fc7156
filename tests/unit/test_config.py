"""In-process tests of the run configuration (slabsph/config.py): loading, ``--set``
overrides, defaults from SCHEMA, immutability, re-validation on replace, the TOML round
trip of the resolved config, and the generated parameter reference docs/parameters.md.
"""

import copy
import dataclasses
from pathlib import Path

import pytest

import slabsph
from slabsph import config as C
from slabsph.config import SCHEMA, Config, ConfigError, load_config, parse_override, tomllib
from slabsph.output import config_to_toml

REPO = Path(__file__).resolve().parents[2]
DOCS = REPO / "docs" / "parameters.md"
REGENERATE = "python -m slabsph.config > docs/parameters.md"
#: The parameter kinds the validator knows (slabsph.config._coerce).
KNOWN_KINDS = {"float", "int", "str", "bool", "floats", "float3", "float_auto", "strings"}

#: The smallest valid configuration: the required keys only (sod, the default problem).
BASE = {
    "run": {"t_end": 0.1},
    "output": {"dir": "out", "times": [0.0, 0.1]},
    "particles": {"n_neutral": 60},
}


def base(**sections):
    """A deep copy of BASE with ``section={key: value}`` merged in."""
    data = copy.deepcopy(BASE)
    for sec, values in sections.items():
        data.setdefault(sec, {}).update(values)
    return data


def typed(d):
    """Nested dict with each leaf replaced by (type, value): equality then also checks types."""
    if isinstance(d, dict):
        return {k: typed(v) for k, v in d.items()}
    if isinstance(d, (list, tuple)):
        return (type(d), [typed(x) for x in d])
    return (type(d), d)


def active_sections(cfg):
    return [s for s in SCHEMA if s not in C.PROBLEM_SECTIONS] + [cfg.run.problem]


# ------------------------------------------------------------------ loading and defaults

def test_load_from_dict():
    cfg = load_config(BASE)
    assert isinstance(cfg, Config)
    assert cfg.run.t_end == 0.1 and isinstance(cfg.run.t_end, float)
    assert cfg.output.dir == "out"
    assert cfg.output.times == (0.0, 0.1)
    assert cfg.particles.n_neutral == 60 and isinstance(cfg.particles.n_neutral, int)
    assert cfg.run.problem == "sod" and cfg.problem.z_interface == SCHEMA["sod"]["z_interface"].default
    assert cfg.source == "<dict>"


def test_load_from_dict_does_not_modify_the_dict():
    data = base(run={"integrator": "euler"})
    before = copy.deepcopy(data)
    load_config(data, ["run.t_end=0.2", "output.times=[0.0, 0.2]"])
    assert data == before


def test_name_labels_errors():
    with pytest.raises(ConfigError, match=r"^my-run: \[run\] t_end: "):
        load_config(base(run={"t_end": -1.0}), name="my-run")


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)
    assert slabsph.ConfigError is ConfigError and slabsph.load_config is load_config


def test_int_for_float_key_becomes_float():
    cfg = load_config(base(run={"t_end": 1}, output={"times": [0, 1]}))
    assert typed(cfg.run.t_end) == (float, 1.0)
    assert typed(cfg.output.times) == (tuple, [(float, 0.0), (float, 1.0)])


def test_config_sections_match_schema():
    fields = {f.name for f in dataclasses.fields(Config)} - {"problem", "source"}
    assert fields == set(SCHEMA) - C.PROBLEM_SECTIONS
    assert C.PROBLEM_SECTIONS <= set(SCHEMA), "every problem needs a section of its own"


def test_defaults_are_filled_in_from_schema():
    cfg = load_config(BASE)
    resolved = cfg.to_dict()
    assert list(resolved) == active_sections(cfg)
    for sec in active_sections(cfg):
        assert list(resolved[sec]) == list(SCHEMA[sec]), f"[{sec}] keys differ from SCHEMA"
        for key, p in SCHEMA[sec].items():
            if key in BASE.get(sec, {}):
                continue
            assert resolved[sec][key] == p.default, f"[{sec}] {key}"


def test_base_holds_exactly_the_required_keys():
    required = {(s, k) for s, ps in SCHEMA.items() if s not in C.PROBLEM_SECTIONS
                for k, p in ps.items() if p.required}
    given = {(s, k) for s, body in BASE.items() for k in body}
    assert required == given


@pytest.mark.parametrize("sec, key", [(s, k) for s, b in BASE.items() for k in b])
def test_missing_required_key_is_an_error(sec, key):
    data = copy.deepcopy(BASE)
    del data[sec][key]
    with pytest.raises(ConfigError, match=rf"\[{sec}\] {key}: is required"):
        load_config(data)


def _is_sweep_file(path) -> bool:
    return "sweep" in tomllib.loads(path.read_text())


SHIPPED = sorted((REPO / "configs").glob("*.toml"))
RUN_CONFIGS = [p for p in SHIPPED if not _is_sweep_file(p)]
SWEEP_FILES = [p for p in SHIPPED if _is_sweep_file(p)]


@pytest.mark.parametrize("path", RUN_CONFIGS, ids=lambda p: p.name)
def test_shipped_configs_are_valid(path):
    cfg = load_config(path)
    assert cfg.source == str(path)


@pytest.mark.parametrize("path", SWEEP_FILES, ids=lambda p: p.name)
def test_shipped_sweep_files_are_valid(path):
    from slabsph.sweep import load_sweep

    sweep = load_sweep(path)
    assert len(sweep.members) >= 2, f"{path.name} expands to {len(sweep.members)} members"


# ------------------------------------------------------------------ --set overrides

def test_override_float():
    cfg = load_config(BASE, ["run.t_end=0.25", "output.times=[0.0,0.25]"])
    assert typed(cfg.run.t_end) == (float, 0.25)


def test_override_int():
    cfg = load_config(BASE, ["particles.n_neutral=128"])
    assert typed(cfg.particles.n_neutral) == (int, 128)


def test_override_list():
    cfg = load_config(BASE, ["output.times=[0.0, 0.05, 0.1]"])
    assert typed(cfg.output.times) == (tuple, [(float, 0.0), (float, 0.05), (float, 0.1)])


def test_override_scalar_for_list_key_is_a_one_element_list():
    assert load_config(BASE, ["output.times=0.1"]).output.times == (0.1,)


@pytest.mark.parametrize("text", ["run.integrator=euler", 'run.integrator="euler"',
                                  " run.integrator = euler "])
def test_override_string(text):
    assert load_config(BASE, [text]).run.integrator == "euler"


def test_override_wins_over_source_and_last_override_wins():
    cfg = load_config(base(run={"integrator": "euler"}),
                      ["run.integrator=euler", "run.integrator=leapfrog"])
    assert cfg.run.integrator == "leapfrog"


def test_override_of_toml_file(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text('[run]\nt_end = 0.1\n[output]\ndir = "out"\ntimes = [0.0, 0.1]\n'
                    '[particles]\nn_neutral = 60\n')
    cfg = load_config(path, ["particles.n_neutral=80", "boundary.kind=reflect"])
    assert cfg.particles.n_neutral == 80 and cfg.boundary.kind == "reflect"


@pytest.mark.parametrize("text, expected", [
    ("run.t_end=1.5", ("run", "t_end", 1.5)),
    ("particles.n_neutral=7", ("particles", "n_neutral", 7)),
    ("output.times=[0, 0.5]", ("output", "times", [0, 0.5])),
    ("run.integrator=euler", ("run", "integrator", "euler")),
    ("output.dir=a=b", ("output", "dir", "a=b")),  # only the first '=' separates
    ("gravity.enabled=true", ("gravity", "enabled", True)),
])
def test_parse_override(text, expected):
    assert parse_override(text) == expected


@pytest.mark.parametrize("text, match", [
    ("run.t_end", "expected section.key=value"),
    ("runt_end=1", "section.key"),
    ("run.t.end=1", "section.key"),
])
def test_parse_override_rejects_bad_syntax(text, match):
    with pytest.raises(ConfigError, match=match):
        parse_override(text)


def test_override_of_a_non_section_is_an_error():
    with pytest.raises(ConfigError, match="not a section"):
        load_config({**BASE, "odd": 1}, ["odd.key=1"])


def test_override_with_unknown_key_suggests():
    with pytest.raises(ConfigError, match=r"\[run\] t_ned: unknown key \(did you mean 't_end'\?\)"):
        load_config(BASE, ["run.t_ned=1"])


# ------------------------------------------------------------------ immutability, replace

def test_sections_are_frozen():
    cfg = load_config(BASE)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.run = None
    for sec in active_sections(cfg):
        obj = cfg.problem if sec in C.PROBLEM_SECTIONS else getattr(cfg, sec)
        key = next(iter(SCHEMA[sec]))
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(obj, key, getattr(obj, key))


def test_to_dict_is_a_copy():
    cfg = load_config(BASE)
    d = cfg.to_dict()
    d["output"]["times"].append(99.0)
    d["run"]["t_end"] = 99.0
    assert cfg.output.times == (0.0, 0.1) and cfg.run.t_end == 0.1


def test_replace_returns_revalidated_copy():
    cfg = load_config(BASE)
    new = cfg.replace(particles={"n_neutral": 90}, run={"integrator": "euler"})
    assert new.particles.n_neutral == 90 and new.run.integrator == "euler"
    assert cfg.particles.n_neutral == 60 and cfg.run.integrator == "leapfrog"
    assert new.source == cfg.source
    assert {**cfg.to_dict(), "particles": None, "run": None} == \
           {**new.to_dict(), "particles": None, "run": None}


@pytest.mark.parametrize("changes, where", [
    ({"particles": {"n_neutral": 1}}, r"\[particles\] n_neutral"),
    ({"run": {"t_end": float("nan")}}, r"\[run\] t_end"),
    ({"run": {"integrator": "leapfrg"}}, r"\[run\] integrator.*did you mean 'leapfrog'"),
    ({"run": {"t_end": 0.05}}, r"\[output\] times"),  # times now beyond t_end
    ({"run": {"t_ned": 1.0}}, r"\[run\] t_ned: unknown key"),
    ({"soundwave": {"rho0": 1.0}}, r"\[soundwave\]"),  # section of another problem
])
def test_replace_rejects_invalid_values(changes, where):
    cfg = load_config(BASE)
    with pytest.raises(ConfigError, match=where):
        cfg.replace(**changes)


# ------------------------------------------------------------------ the schema itself

@pytest.mark.parametrize("sec, key", [(s, k) for s, ps in SCHEMA.items() for k in ps])
def test_schema_entry_is_documented_and_well_formed(sec, key):
    p = SCHEMA[sec][key]
    assert isinstance(p.doc, str) and p.doc.strip(), f"[{sec}] {key} has no doc string"
    assert p.kind in KNOWN_KINDS, f"[{sec}] {key}: unknown kind {p.kind!r}"
    if p.required:
        assert p.default is None
    if p.choices and p.kind == "strings":
        assert set(p.default) <= set(p.choices), f"[{sec}] {key}: default not among the choices"
    elif p.choices:
        assert p.default in p.choices, f"[{sec}] {key}: default not among the choices"


# ------------------------------------------------------------------ TOML round trip

def _roundtrip(cfg):
    return load_config(tomllib.loads(config_to_toml(cfg)))


ROUNDTRIP_CASES = {
    "defaults": BASE,
    "non-defaults": base(run={"integrator": "euler", "seed": 7},
                         output={"dir": 'odd "dir" \\ name', "times": [0.0, 1e-8, 0.1]},
                         particles={"h_tolerance": 1e-12},
                         timestep={"dt_max": 1e-3, "criteria": "paper"},
                         boundary={"kind": "reflect", "zmin": -2.0, "zmax": 3.5},
                         sod={"left": [2.0, 0.1, 3.0], "z_interface": 0.25}),
}


@pytest.mark.parametrize("data", ROUNDTRIP_CASES.values(), ids=ROUNDTRIP_CASES.keys())
def test_toml_roundtrip_of_dict_config(data):
    cfg = load_config(data)
    assert typed(_roundtrip(cfg).to_dict()) == typed(cfg.to_dict())


@pytest.mark.parametrize("path", RUN_CONFIGS, ids=lambda p: p.name)
def test_toml_roundtrip_of_shipped_config(path):
    cfg = load_config(path)
    assert typed(_roundtrip(cfg).to_dict()) == typed(cfg.to_dict())


# ------------------------------------------------------------------ the parameter reference

def test_schema_markdown_mentions_every_key_in_its_section():
    md = C.schema_markdown()
    blocks = {}
    for block in md.split("\n## ")[1:]:
        heading = block.split("\n", 1)[0]
        blocks[heading.split("]")[0] + "]"] = block
    assert set(blocks) == {f"[{s}]" for s in SCHEMA}
    for sec, params in SCHEMA.items():
        for key, p in params.items():
            row = [ln for ln in blocks[f"[{sec}]"].splitlines() if ln.startswith(f"| `{key}` |")]
            assert len(row) == 1, f"[{sec}] {key} missing from schema_markdown()"
            assert p.doc in row[0]


def test_docs_parameters_md_is_up_to_date():
    assert DOCS.is_file(), f"{DOCS} is missing; generate it with: {REGENERATE}"
    expected = C.schema_markdown() + "\n"  # print() adds the final newline
    assert DOCS.read_text() == expected, \
        f"docs/parameters.md is stale (SCHEMA changed); regenerate it with: {REGENERATE}"
