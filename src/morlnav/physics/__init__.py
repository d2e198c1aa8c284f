"""A second opinion on the world: the stages in MuJoCo with a wheeled TurtleBot3 Burger
(:mod:`.mujoco_world`). Optional: ``pip install -e ".[mujoco]"``."""
