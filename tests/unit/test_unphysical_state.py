"""A density solve that fails on an unphysical state says what is unphysical about it.

A particle whose internal energy falls to or below zero has a NaN sound speed; within a
step or two its velocity, position and neighbours are NaN, and the smoothing-length solve
fails. The error then names the non-finite fields and the energies at or below zero,
rather than only a particle "at z = nan"."""

from types import SimpleNamespace

import numpy as np
import pytest

import slabsph
from slabsph.errors import SimulationError
from slabsph.physics.neutral import unphysical_state
from tests.helpers.runs import CONFIGS


def _state(**fields):
    n = 6
    base = {"ids": np.arange(100, 100 + n), "z": np.linspace(0.0, 1.0, n), "v": np.zeros(n),
            "u": np.ones(n)}
    base.update(fields)
    return SimpleNamespace(**base)


def test_a_physical_state_adds_nothing():
    assert unphysical_state(_state()) == ""


def test_non_finite_fields_and_energies_at_or_below_zero_are_named():
    u = np.array([1.0, 0.5, -0.25, 0.0, np.nan, 2.0])
    v = np.array([0.0, np.inf, 0.0, 0.0, 0.0, np.nan])
    text = unphysical_state(_state(u=u, v=v))
    assert "2 neutrals with a non-finite v (the first, id 101)" in text, text
    assert "1 neutrals with a non-finite u (the first, id 104)" in text, text
    assert "2 neutrals with u <= 0 (the lowest, u = -0.25 at id 102, z = 0.4)" in text, text
    assert "non-finite z" not in text, text


def test_a_negative_energy_ends_the_run_with_the_cause_in_the_error(tmp_path):
    cfg = slabsph.load_config(CONFIGS / "sod.toml", [f'output.dir="{tmp_path}"'])
    sim = slabsph.Simulation(cfg)
    sim.neutrals.u[40] = -0.5
    with pytest.raises(SimulationError) as err:
        for _ in range(10):
            sim.step()
    text = str(err.value)
    assert "the state is unphysical" in text and "non-finite u" in text, text
