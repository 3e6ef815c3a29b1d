"""Sub-commands of the ``fdident`` CLI (one module each)."""
