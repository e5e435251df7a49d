"""Design studies: design variables addressed by path, and model variants."""

from toggledyn.design.variables import DesignVariable, get_value, variant

__all__ = ["DesignVariable", "get_value", "variant"]
