"""What a run is judged by and how it is drawn: metrics, figures and animation.

:mod:`.metrics` (``qf.metrics``) turns a :class:`~qpformation.SimResult` into numbers;
:mod:`.plot` (``qf.plot``, matplotlib) draws the paper's figures and a run's,
:mod:`.animation` its motion, and :mod:`.frames` the team at one instant as an RGB
array (the environments' ``render``).
"""
