"""Numerical building blocks shared by the models and the controllers (no MuJoCo import).

`mjcsd.maths.filters` holds the digital filter designs the flight controller uses (PT1/PT2/PT3,
biquad low-pass and notch as Betaflight designs them, a soft-mount resonance), their frequency
responses, and compiled per-sample kernels.  New code that needs a filter takes it from there.
"""
