"""The torque policies' names, in a module that imports nothing: the command line's help
texts take them from here without loading numpy (``hamcheck.data.policies`` holds the
policies themselves)."""

# The paper's four, torques drawn ahead. The one list of them: eval's test seeds depend on
# this order (hamcheck.evaluate.seeds.POLICY_ORDER is this tuple).
OPEN_LOOP = ("sinusoidal", "gp", "spline", "zero")
TRACKING = "tracking"  # closed loop, for any arm: hamcheck.data.tracking
POLICIES = (*OPEN_LOOP, TRACKING)
