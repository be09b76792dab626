"""The ``bruce`` command line.

Each module of this package that defines ``register(subparsers)`` adds one subcommand (discovered at start-up, so a
new area needs no edit elsewhere). Modules must import heavy dependencies (pinocchio, mujoco, numba kernels) inside
their command functions so ``bruce --help`` stays fast. Command functions take the parsed ``args`` and return an
exit code (or ``None`` for 0); a :class:`bruce.errors.UserError` becomes one line on stderr and exit code 2.
"""
