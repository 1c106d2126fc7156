"""Property-based tests of the config loader (hypothesis): any mutation of a valid config
either loads or raises ConfigError, never another exception (issue 7)."""

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from slabsph.config import SCHEMA, ConfigError, load_config

BASE = {
    "run": {"problem": "sod", "t_end": 0.1},
    "output": {"dir": "out", "times": [0.0, 0.1]},
    "particles": {"n_neutral": 60},
    "boundary": {"kind": "reflect"},
}

_values = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.lists(st.text(max_size=6), max_size=3), st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)
_sections = st.sampled_from(list(SCHEMA) + ["bogus", ""])


@st.composite
def _mutated(draw):
    data = {k: dict(v) for k, v in BASE.items()}
    for _ in range(draw(st.integers(1, 4))):
        sec = draw(_sections)
        keys = list(SCHEMA.get(sec, {})) + ["nonsense"]
        key = draw(st.sampled_from(keys))
        action = draw(st.sampled_from(["set", "delete", "replace_section"]))
        if action == "replace_section":
            data[sec] = draw(_values)
        elif action == "delete":
            if isinstance(data.get(sec), dict):
                data[sec].pop(key, None)
        else:
            if not isinstance(data.get(sec), dict):
                data[sec] = {}
            data[sec][key] = draw(_values)
    return data


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_mutated())
def test_mutations_load_or_raise_config_error(data):
    try:
        load_config(data)
    except ConfigError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=40))
def test_override_strings_load_or_raise_config_error(text):
    try:
        load_config(BASE, [text])
    except ConfigError:
        pass
