"""Balance capability (DeHart, Gorbet & Kulic): generalized gains, weighted induced norms, the 3D 5-link biped
and its design optimization, and BRUCE's gains with a stance foot as the passive contact.

- :mod:`bruce.analysis.gains`: readable reference of eqs. (1)-(17) and Table I (numpy).
- :mod:`bruce.analysis.norms`: weighted induced 1-, 2-, inf-norms (eq. 22).
- :mod:`bruce.analysis.kernels`: the same math as numba kernels (preallocated; used by the grids and monitor).
- :mod:`bruce.analysis.biped5`: the 5-link biped (Table II, ranges (23)), global objectives (19), optimizer (18).
- :mod:`bruce.analysis.bruce_gains`: BRUCE's gains from the pinocchio model.
- :mod:`bruce.analysis.monitor`: the pure ``GainMonitor`` component (pose -> gain record).
"""
