"""Status codes of a swept grid point (the ``status`` column of sweep.csv).

0 ok; 1 the kernel reported a non-finite state; 2 the kernel finished but a metric is not finite; 3 the
simulation raised an exception. Failed points have NaN metrics and a ``reason``.
"""

STATUS_OK, STATUS_NONFINITE, STATUS_BAD_J, STATUS_ERROR = 0, 1, 2, 3
