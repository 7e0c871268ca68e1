"""birdie: a hardware-in-the-loop stack for a Barrett WAM that returns badminton shuttlecocks.

The repository's top-level folders are the subpackages: ``birdie.bus`` (messages, Zenoh,
node runtime, MCAP), ``birdie.launch`` (launch files, supervisor, the ``birdie`` CLI),
``birdie.drivers`` (camera tracker, WAM joint driver), ``birdie.estimation`` (shuttle EKF,
interception), ``birdie.control`` (ProMP, Ruckig, hitting controller), ``birdie.learning``
(entropic-risk policy search), ``birdie.simrig`` (the MuJoCo rig) and ``birdie.harness``
(the in-process episode and learning loop that ties the rig to the stack).
"""

__version__ = "0.1.0"


class BirdieError(Exception):
    """Root of every error birdie raises on purpose; each package derives its own."""
