"""The ``ctcs`` command line (SPEC §10)."""
