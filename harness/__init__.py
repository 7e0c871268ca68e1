"""The harness: the only code that ties the sim rig to the stack.

It sits above ``control``, ``estimation``, ``learning`` and ``simrig`` and below ``launch``:
the in-process episode (rig physics, simulated camera observations, the project's own
triangulation and EKF, the stroke planner and the driver's safety filter), the learning
loop over it (``birdie learn``, ``birdie experiment wam-badminton``), the detector's sensor
model measured on rendered frames, and the inverse-kinematics baseline policy maker (which
fits on the rig's truth). Evaluations that run the process graph (``birdie rally``,
``birdie eval tracking``) start the launcher and so live in ``launch``.
"""
