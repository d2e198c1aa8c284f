"""On the robot: export a trained policy (:mod:`.export`), the NumPy-only runtime that acts
with it (:mod:`.runtime`), the ROS 2 / ROS 1 node scripts, and a simulated robot on a real
ROS graph (:mod:`.simrobot`, :mod:`.graph`). docs/DEPLOY.md is the guide."""
