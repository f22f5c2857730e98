"""Reporting: runs (the data model), phases, compare, figures, the coach report and export.
Reads results through ``vaultopt.results``; re-simulates through ``vaultopt.solve``.
"""
