"""The harness: the only code that ties the sim rig to the stack.

It sits above ``control``, ``estimation``, ``learning`` and ``simrig`` and below ``launch``:
the in-process episode (rig physics, simulated camera observations, the project's own
triangulation and EKF, the stroke planner and the driver's safety filter), the learning
loop over it (``birdie learn``, ``birdie experiment wam-badminton``), evaluations against
the rig's truth (``birdie eval tracking``) and the inverse-kinematics baseline policy maker.
"""
