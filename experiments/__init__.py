"""The shipped experiment files: one TOML file per experiment (package data, not code).

In an installed copy this folder is ``qpformation/experiments/``; ``qpformation list``
names them, ``qpformation show NAME`` prints one.
"""
