"""mjcsd: a MuJoCo testbed for indicators of resilience.

Critical-slowing-down statistics (trailing moving-average detrending, then rolling lag-1
autocorrelation) computed on a controller's own actuator signals warn that a closed-loop robot
is drifting towards instability before it fails.  See van Beers, Kim, Solanki and de Visser,
"Indicators of resilience for autonomous control systems".
"""

__version__ = "0.1.0"
