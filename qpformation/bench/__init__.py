"""``qpformation bench``: timings of the laws, the QP filter, its backends and the simulator."""
