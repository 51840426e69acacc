"""Implementations of the ``uqh-empc`` subcommands, one module each (``configure(parser)`` and ``run(args)``)."""
