"""One BGR colour per robot (up to 8), chosen to stay apart on white and grey: the pictures of the grid world
(tbde.evaluation.render) and of the physics harness (tbde.physics.render) draw robot i alike."""

ROBOT_COLOURS = [(200, 80, 0), (0, 90, 230), (40, 160, 40), (160, 40, 160),
                 (0, 170, 200), (120, 90, 40), (90, 0, 190), (200, 150, 0)]
