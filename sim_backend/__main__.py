"""``python -m sim_backend``: the emulator (:mod:`sim_backend.cli`)."""

from sim_backend.cli import main

raise SystemExit(main())
