"""Sub-commands of the ``trustloc`` command line beyond the core ones in :mod:`trustloc.cli`.

Each module defines ``register(sub)``: it adds its parser(s) to the ``argparse`` sub-parsers
object ``sub`` and binds the handler with ``set_defaults(func=handler)``; a handler takes the
parsed arguments and returns the exit status. Handlers raise :class:`trustloc.errors`
exceptions for bad input; :func:`trustloc.cli.main` turns them into one line and status 1.
List a new module in :data:`trustloc.cli.COMMAND_MODULES`.
"""
