"""Lock-step experiments of the paper scenario: runner, metrics, plots, results page."""

OBSERVER_KINDS = ("hosm", "gmo", "fd", "truth", "truth-velocity", "truth-force")
"""What ``wamrt experiment --observer`` accepts (here, so that parsing arguments imports no PyBullet)."""

PAIRINGS = ("equal", "paper")
"""What ``wamrt experiment --compare --pairing`` accepts: which models the controllers are given
(``wamrt.experiment.compare``)."""
STARTS = ("task", "home")
"""Where a lock-step run starts: ``task``, at rest at the paper's start pose, the paper's motion at once (the
paper's figures); ``home``, at the WAM's power-on pose with the daemon's approach first (what ``make run``
does)."""
