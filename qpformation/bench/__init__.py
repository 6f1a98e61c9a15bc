"""``qpformation bench``: timings of the control laws, the QP filter, its backends and the simulator."""
