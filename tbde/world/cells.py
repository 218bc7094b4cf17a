"""The paper's 8-bit encoding of a robot's map (section 4.2): unknown 0, obstacle 100, free 200."""

UNKNOWN = 0
OBSTACLE = 100
FREE = 200
