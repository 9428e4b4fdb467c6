"""Set mathematics of the offline design: it knows no robot.

- :mod:`.polytope`, :mod:`.zonotope` (with :mod:`.frozen_arrays`): H-polytopes and zonotopes;
- :mod:`.lp`: the one LP routine every set operation goes through;
- :mod:`.invariant_sets`: robust positively invariant sets (the tube Φ_K);
- :mod:`.tracking_set`: the maximal admissible invariant set for tracking Ω.

It imports nothing from the rest of :mod:`fmus.design` nor from :mod:`fmus.runtime.robot`.
"""
