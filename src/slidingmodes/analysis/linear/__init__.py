"""Linear sampled-data analysis of a closed loop, built on python-control.

The generic machinery, knowing no scenario: a world linearized at an operating point and
discretized exactly with the zero-order hold with its sensors' sampling and averaging
(:mod:`.plant`), the controller's own difference equations read off the reference controller
object (:mod:`.identify`), the link of a split teleoperator and the closed loop with its spectral
radius, poles and gain / phase / delay margins at the actuator inputs (:mod:`.mode`,
:mod:`.loop`), the figure (:mod:`.figure`), the describing-function prediction of a relay's
limit cycle (:mod:`.describing`) and bisection of a limit (:mod:`.bisect`). What a scenario's
modes and operating points are is :mod:`slidingmodes.linearize`'s.
"""

from .bisect import bisect_limit
from .loop import Margins, ModeResult
from .mode import ModeSpec, SiteSpec, analyze_mode

__all__ = ["Margins", "ModeResult", "ModeSpec", "SiteSpec", "analyze_mode", "bisect_limit"]
