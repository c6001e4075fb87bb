"""The ``oolglove`` command line: one module per subcommand (see `oolglove.cli.main`)."""
