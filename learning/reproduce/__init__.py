"""Reproduction of the paper's Figures 4-8 and claims C1-C8.

:mod:`plan` (what runs), :mod:`adapter` (the one seam to :mod:`learning.train`),
:mod:`executors` (local process pool or Ray), :mod:`sweep` (the runner and its progress
display), :mod:`results` (result files and statistics), :mod:`claims` (verdicts),
:mod:`figures` (PNG), :mod:`report` (``REPORT.md``). Importing the package imports nothing
heavy.
"""
