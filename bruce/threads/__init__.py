"""The processes of the stack: each module wraps one pure component in a loop over the blackboard.

- :mod:`~bruce.threads.component`: the component contract (named inputs/outputs, ``step``).
- :mod:`~bruce.threads.estimation`, :mod:`~bruce.threads.high_level`, :mod:`~bruce.threads.low_level`,
  :mod:`~bruce.threads.sim_driver`: the components of the stack.
- :mod:`~bruce.threads.inline`: all components stepped in order in one process (tests, sweeps).
- :mod:`~bruce.threads.process`: one component per OS process over shared memory, lockstep or real time.
- :mod:`~bruce.threads.supervisor`: start, watch and stop a stack of processes.
"""
