"""Sprung-mass identification from a static pressure and height reading (Sec. 3, Fig. 4(b)).

The paper's argument: omega_tr (Eq. 9) depends on the sprung mass, so the controller must know M;
in static conditions the spring carries the load, M g = p_g A_s(z) (Newton's law at rest, ERRATA 1
and 4: GAUGE pressure times effective area), so a pressure gauge and the LVDT suffice to determine M
and then omega_tr.

Two ways to do that are built and compared, one module per concern:

- `static_reading`: the model function (`static_reading_expressions`, `static_reading_function`,
  `identify`): M = p A_s(z) / g and Eqs. (9), (10), (8) at the read operating point, as sympy
  expressions and as a CasADi SX graph for the firmware's start-up routine;
- `static_test` and `regression`: the paper's route, a static test (`simulate_static_test`) and
  a regression M(p, z) fitted to it (`fit_mass_map`, Fig. 4(b));
- `accuracy`: `mass_error_report` puts both through noisy static readings at the equilibrium of
  70-130 kg and reports the mass error and the resulting f_tr error;
- `mass_report`: `figure4b` and `report`, which writes everything to a folder;
- `startup`: the firmware's start-up reading from ADC counts (`startup_counts`,
  `reading_from_counts`, `startup_rig`).

This module keeps every name importable as `pneugen.identify.mass.<name>`.
"""

from .accuracy import MassErrorReport, mass_error_report
from .mass_report import figure4b, report
from .regression import MassMap, fit_mass_map
from .startup import reading_from_counts, startup_counts, startup_rig
from .static_reading import (Identification, Plausibility, StaticReadingExpressions, identify,
                             mod2_layout, p_meas, static_reading_expressions,
                             static_reading_function, z_meas)
from .static_test import (DEFAULT_CHARGE_MASSES, StaticTest, default_charges, mass_reading_std,
                          reading_std, simulate_static_test)

__all__ = ["DEFAULT_CHARGE_MASSES", "Identification", "MassErrorReport", "MassMap", "Plausibility",
           "StaticReadingExpressions", "StaticTest", "default_charges", "figure4b",
           "fit_mass_map", "identify", "mass_error_report", "mass_reading_std", "mod2_layout",
           "p_meas", "reading_from_counts", "reading_std", "report", "simulate_static_test",
           "startup_counts", "startup_rig", "static_reading_expressions",
           "static_reading_function", "z_meas"]
