"""Sub-commands of the ``ukdyn`` CLI (one module each)."""
