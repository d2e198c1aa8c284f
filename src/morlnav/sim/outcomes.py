"""Episode outcome codes, named as in the reference project."""

NONE = 0
SUCCESS = 1
COLLISION_WALL = 2  # arena walls and static boxes
COLLISION_OBSTACLE = 3  # moving obstacles
TIMEOUT = 4

OUTCOME_NAMES = ("NONE", "SUCCESS", "COLLISION_WALL", "COLLISION_OBSTACLE", "TIMEOUT")

