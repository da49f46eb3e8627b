"""Identification of rig quantities from measurements (Sec. 3: the sprung mass from a static
pressure and height reading)."""

from .accuracy import mass_error_report
from .mass_report import figure4b, report
from .regression import MassMap, fit_mass_map
from .static_reading import (Identification, Plausibility, StaticReadingExpressions, identify,
                             mod2_layout, static_reading_expressions, static_reading_function)
from .static_test import StaticTest, default_charges, simulate_static_test

__all__ = ["Identification", "MassMap", "Plausibility", "StaticReadingExpressions", "StaticTest",
           "default_charges", "figure4b", "fit_mass_map", "identify", "mass_error_report",
           "mod2_layout", "report", "simulate_static_test", "static_reading_expressions",
           "static_reading_function"]
