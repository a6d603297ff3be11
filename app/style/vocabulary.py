"""The project's shared vocabulary: the Effort factors, their scale, the blend weights and the
regressor kinds.

Every layer reads these names from here (the core, the database tables and their check
constraints, the request schemas, the services and the command line); the front end keeps
the same values in ``frontend/effort.js``, and a test compares the two. The module imports
nothing, so any layer may import it without pulling in the rest of the core.

>>> FACTORS
('flow', 'weight', 'time')
>>> EFFORT_RANGE, ALPHA_RANGE
((-3.0, 3.0), (-0.25, 1.25))
"""

from __future__ import annotations

__all__ = ["ALPHA_RANGE", "EFFORT_RANGE", "FACTORS", "MODEL_KINDS"]

#: The three Laban Movement Analysis Effort factors, in the order of every (n, 3) Effort
#: array: Flow (bound -> free), Weight (light -> strong), Time (sustained -> sudden).
FACTORS: tuple[str, str, str] = ("flow", "weight", "time")

#: Closed interval of an Effort value (a rating, an estimate, a transfer target).
EFFORT_RANGE: tuple[float, float] = (-3.0, 3.0)

#: Closed interval of a blend's interpolation weight alpha (the paper's [-0.25, 1.25]: values
#: outside [0, 1] extrapolate). The motion core accepts a wider interval
#: (``app.motion.time_warp.ALPHA_LIMITS``); this one is what blends are made with.
ALPHA_RANGE: tuple[float, float] = (-0.25, 1.25)

#: Style regressors, as named in requests, trained-model rows and reports: the linear
#: interpolation baseline, ridge, kernel ridge and support vector regression.
MODEL_KINDS: tuple[str, ...] = ("linear", "ridge", "krr", "svr")
