"""Circuit-breaker operations: breaker results, the dynamic margin and sequences."""

from toggledyn.breaker.margin import DynamicMargin, dynamic_margin
from toggledyn.breaker.results import BreakerResults, PoleResult, breaker_results
from toggledyn.breaker.sequence import SequenceResult, run_sequence

__all__ = ["BreakerResults", "DynamicMargin", "PoleResult", "SequenceResult",
           "breaker_results", "dynamic_margin", "run_sequence"]
