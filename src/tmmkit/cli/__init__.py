"""The ``tmmkit`` command line tool (one sub-command group per capability)."""
