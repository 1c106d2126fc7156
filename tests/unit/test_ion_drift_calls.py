"""The argument lists of ``ion_rates`` that ``TwoFluid.ion_drift`` keeps between calls on a
free slab: a kept list must act on the particles' current state (the same drift as a list
built anew after the ions moved), and must not outlive a change of the parameters (the
error of a solve capped at one iteration, with the ion that failed)."""

import dataclasses
import re

import numpy as np
import pytest

import slabsph
from slabsph.errors import SmoothingLengthError
from tests.helpers.runs import CONFIGS


def _small_seed(tmp_path):
    cfg = slabsph.load_config(CONFIGS / "seed_paper.toml", [f'output.dir="{tmp_path}"', "particles.n_neutral=200",
                                            "particles.n_ion=200"])
    sim = slabsph.Simulation(cfg)
    sim.step()
    return sim


def test_a_kept_argument_list_acts_on_the_current_state(tmp_path):
    sim = _small_seed(tmp_path)
    two, ps, ions = sim.twofluid, sim.neutrals, sim.ions
    two.drift_rate(ps, ions, sim.hydro.layout)          # the list of the drift stages, kept
    assert two._calls, "no argument list was kept on a free slab"
    sim.step()                                          # every ion and neutral moves
    state = ps.copy(), ions.copy()                      # (the solves start from the last h)
    kept = two.drift_rate(ps, ions, sim.hydro.layout)[0].copy()
    state[0].copy(into=ps)
    state[1].copy(into=ions)
    two._calls.clear()
    fresh = two.drift_rate(ps, ions, sim.hydro.layout)[0]
    np.testing.assert_array_equal(kept, fresh, err_msg="the kept argument list gave another drift")


def test_new_parameters_build_a_new_list(tmp_path):
    sim = _small_seed(tmp_path)
    two, ps, ions = sim.twofluid, sim.neutrals, sim.ions
    two.drift_rate(ps, ions, sim.hydro.layout)
    two.params = dataclasses.replace(two.params, h_max_iter=1)
    ions.h *= 3.0                                       # guesses one iteration cannot repair
    with pytest.raises(SmoothingLengthError, match="ions among ions") as err:
        two.drift_rate(ps, ions, sim.hydro.layout)
    z_bad = float(re.search(r"at z = (\S+)", str(err.value)).group(1))
    miss = float(np.min(np.abs(ions.z - z_bad)))
    assert miss <= 1e-5 * abs(z_bad), (
        f"no ion at the z = {z_bad} of the message (nearest {miss:.3g} away): {err.value}")
