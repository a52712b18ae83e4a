"""Physical parameters: plain data with no MuJoCo (or CasADi) import.

The plants (`mjcsd.systems`) and the controllers (`mjcsd.control`) both read their numbers from
here, so a controller's model knowledge and the simulated physics cannot drift apart, and the
controllers never import a plant module.  One module per robot: `quadrotor`, `cartpole`.
"""
