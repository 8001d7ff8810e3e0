"""The ``vessel-cosim`` command line: :func:`cosim.cli.main.main` and one module per command."""
