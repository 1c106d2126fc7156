"""Code units and conversions to physical units (SPEC section 1).

The paper's unit system: ``[l] = 200 AU``, ``[t] = 10^3 yr`` with ``1 yr = 3.0e7 s``
(the value all of the paper's code-unit numbers are consistent with), ``G = 1`` and
``mu0 = 1``. Every derived unit follows from these; nothing is typed in twice.

Physics code works in code units only. This module is what plots, logs and the
snapshot ``/Units`` group use to speak physical units.
"""

from __future__ import annotations

import math

# --- physical constants (SI) --------------------------------------------------------
AU_M = 1.495978707e11            #: astronomical unit [m]
YEAR_S = 3.0e7                   #: the paper's year [s] (not the Julian year)
G_SI = 6.674e-11                 #: Newton's constant [m^3 kg^-1 s^-2]
MU0_SI = 4.0e-7 * math.pi        #: vacuum permeability [kg m A^-2 s^-2]
M_H_KG = 1.6735575e-27           #: hydrogen atom mass [kg]

# --- the code unit system -----------------------------------------------------------
LENGTH_M = 200.0 * AU_M                           #: [l]
TIME_S = 1.0e3 * YEAR_S                           #: [t]
MASS_KG = LENGTH_M**3 / (G_SI * TIME_S**2)        #: [m] so that G = 1 (4.46e29 kg)
DENSITY_SI = MASS_KG / LENGTH_M**3                #: [rho] (1.67e-11 kg m^-3)
VELOCITY_SI = LENGTH_M / TIME_S                   #: [v] (0.997 km/s)
ENERGY_PER_MASS_SI = VELOCITY_SI**2               #: [u] (0.994e6 J/kg)
CHARGE_C = math.sqrt(MASS_KG * LENGTH_M / MU0_SI)  #: [charge] so that mu0 = 1
CURRENT_A = CHARGE_C / TIME_S                     #: [I]
MAGNETIC_T = MASS_KG / (TIME_S * CHARGE_C)        #: [B] = sqrt(mu0 [rho]) [v] = 4.56 uT

#: k_B / m_H in code units per kelvin, the paper's rounded value (8.3e-3 [u]/K).
KB_OVER_MH = 8.3e-3

# --- CGS factors used by the snapshot /Units group (SWIFT convention) ---------------
UNIT_MASS_CGS = MASS_KG * 1.0e3
UNIT_LENGTH_CGS = LENGTH_M * 1.0e2
UNIT_TIME_CGS = TIME_S
UNIT_CURRENT_CGS = CURRENT_A
UNIT_TEMPERATURE_CGS = 1.0


def number_density_cm3(rho_code, mu=1.0):
    """Number density in cm^-3 of particles of mean mass ``mu m_H`` at code density."""
    return rho_code * DENSITY_SI / (mu * M_H_KG) * 1.0e-6


def length_au(z_code):
    """Length in AU."""
    return z_code * (LENGTH_M / AU_M)


def time_yr(t_code):
    """Time in the paper's years."""
    return t_code * (TIME_S / YEAR_S)


def velocity_kms(v_code):
    """Velocity in km/s."""
    return v_code * VELOCITY_SI * 1.0e-3


def magnetic_uT(b_code):
    """Magnetic flux density in microtesla."""
    return b_code * MAGNETIC_T * 1.0e6


def rate_cgs(rate_code):
    """Energy rate per unit mass [u]/[t] in erg g^-1 s^-1."""
    return rate_code * ENERGY_PER_MASS_SI / TIME_S * 1.0e4


def density_cgs(rho_code):
    """Mass density in g cm^-3."""
    return rho_code * DENSITY_SI * 1.0e-3
