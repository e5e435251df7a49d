"""Design studies: variables addressed by path, model variants, responses, and the
study runner (sweep, sensitivity, optimize, minimum-energy, Monte Carlo)."""

from toggledyn.design.margin import DynamicMargin, dynamic_margin
from toggledyn.design.responses import RESPONSES, compute_responses, scale_closing_energy
from toggledyn.design.search import Bracket, bracket_boundary
from toggledyn.design.study import load_study, run_study, study_from_dict
from toggledyn.design.variables import DesignVariable, get_value, variant

__all__ = ["RESPONSES", "Bracket", "DesignVariable", "DynamicMargin", "bracket_boundary",
           "compute_responses", "dynamic_margin", "get_value", "load_study", "run_study",
           "scale_closing_energy", "study_from_dict", "variant"]
