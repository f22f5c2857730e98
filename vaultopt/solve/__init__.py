"""Solving: forward simulation (IDAS), direct collocation (Ipopt), the optimise workflow,
inverse dynamics. Built on ``vaultopt.model`` and the problem types of ``vaultopt.problem``.
"""
