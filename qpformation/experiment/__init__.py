"""The experiment side: experiment files, running them, their tables, figures and report.

The experiment files shipped with the package live in ``data/`` beside this file
(:func:`qpformation.experiments.shipped_experiments`).
"""

from __future__ import annotations

__all__: list[str] = []
