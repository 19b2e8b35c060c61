"""The ``sfop`` command line (installed as the ``sfop_cli`` package)."""
