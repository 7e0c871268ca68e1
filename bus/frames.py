"""World-frame conventions every process shares (DESIGN.md, "Frames").

World frame: origin on the floor directly below the WAM base, z up, x from the robot
towards the net (serves come from +x). These are defaults of configuration, not
hidden constants: launch files pass them to the rig, the estimator and the controller.
"""

from __future__ import annotations

WORLD_FRAME = "world"

#: Height of the WAM base frame (DH frame 0, joint-1 axis vertical) above the floor [m].
WAM_BASE_HEIGHT = 1.0

#: Default hitting plane x = x_hit in the world frame [m].
DEFAULT_X_HIT = 0.7

#: Net plane x position [m] and height at the posts [m] (1.524 m at the centre).
NET_X = 3.0
NET_HEIGHT_POSTS = 1.55
NET_HEIGHT_CENTRE = 1.524

#: Half-length of a badminton court [m]: baselines at NET_X -/+ this.
COURT_HALF_LENGTH = 6.7
#: Doubles court width [m].
COURT_WIDTH = 6.1

#: Racket geometry on the WAM tool plate (DH frame 7): shaft along the flange z axis,
#: string-bed centre at RACKET_BED_OFFSET along z, string-bed normal along flange x,
#: head an ellipse with semi-axes RACKET_HEAD_SEMI_Z (along z) and RACKET_HEAD_SEMI_Y.
RACKET_LENGTH = 0.68
RACKET_BED_OFFSET = 0.565
RACKET_HEAD_SEMI_Z = 0.115
RACKET_HEAD_SEMI_Y = 0.10


#: Camera frame names are f"camera_{id}" (OpenCV optical convention: x right, y down, z forward).
def camera_frame(camera_id: str) -> str:
    """The TF frame name of a camera."""
    return f"camera_{camera_id}"
