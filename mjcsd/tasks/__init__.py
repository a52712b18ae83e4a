"""Tasks: what each robot is asked to do, when it has failed, and the conditions of one run.

`quadrotor` holds the quadrotor's task (`QuadrotorTask`, the loss-of-control limits, the
outcomes) and `FlightConfig`, the flight both loops fly.  The cart-pole's task, `CartPoleTask`,
needs nothing above its plant and stays beside it in `mjcsd.systems.cartpole`.
"""
