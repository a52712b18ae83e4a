"""The environments' demo: a random policy and the built-in INDI on `mjcsd/Quadrotor-v0` with an LOE ramp.

Records each episode with Gymnasium's `RecordVideo` (headless: MUJOCO_GL=egl; without OpenGL or
moviepy it says so and runs without video) and prints the in-step alarm's lead time.
Example: `MUJOCO_GL=egl python experiments/envs_demo.py --seed 0 --out renders/envs_demo`.
"""

from mjcsd.cli import exit_on_interrupt
from mjcsd.cli.envs_demo import main

if __name__ == "__main__":
    exit_on_interrupt(main)()
