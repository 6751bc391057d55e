"""A scenario's sampled closed loop, linearized in each of its modes (``slidingmodes analyze``).

:func:`analyze` builds the scenario (:mod:`.adapter`, the one place that reads scenarios), the
modes of its family and their operating points (:mod:`.modes`), each mode's closed loop with the
generic machinery of :mod:`slidingmodes.analysis.linear`, and on request the stability limits of
its parameters (bisection on the linear model). :func:`~.precheck.check_before_run` is the check
``run`` makes first.
"""

from .analyze import AnalysisResult, Limit, analyze

__all__ = ["AnalysisResult", "Limit", "analyze"]
