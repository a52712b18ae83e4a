"""mjcsd: a MuJoCo testbed for indicators of resilience.

Critical-slowing-down statistics (trailing moving-average detrending, then rolling lag-1
autocorrelation) computed on a controller's own actuator signals warn that a closed-loop robot
is drifting towards instability before it fails.  See van Beers, Kim, Solanki and de Visser,
"Indicators of resilience for autonomous control systems".
"""

from mjcsd import _gl  # noqa: F401  (sets MUJOCO_GL before anything imports mujoco)

__version__ = "0.1.0"
