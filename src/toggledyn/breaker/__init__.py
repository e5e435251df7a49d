"""Circuit-breaker operations: breaker results and sequences (the dynamic margin, a
design search, is :mod:`toggledyn.design.margin`)."""

from toggledyn.breaker.results import BreakerResults, PoleResult, breaker_results
from toggledyn.breaker.sequence import SequenceResult, run_sequence

__all__ = ["BreakerResults", "PoleResult", "SequenceResult", "breaker_results",
           "run_sequence"]
