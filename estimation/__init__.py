"""birdie.estimation: the shuttle's flight, its EKF, the track life cycle and the
hitting-plane prediction.

flight.py (drag ODE, RK4 with the state-transition matrix), noise.py (process noise),
observation.py, ekf.py (EKF over [p, v, 1/L] on filterpy), seeds.py and track_config.py /
track.py (gating, tentative → confirmed → lost), intercept.py (plane crossing with
covariance), estimator.py (protobuf in and out), node.py (``birdie estimator``),
scoring.py (the scores of ``birdie eval tracking``, which lives in ``birdie.harness``).
"""
