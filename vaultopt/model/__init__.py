"""The physics: elliptic integrals, the athlete chain, the elastica pole, the coupled vault.

Written once in CasADi symbolics (``vault.VaultModel``); the simulator and the collocation in
``vaultopt.solve`` evaluate the same expressions. Imports nothing of vaultopt above it.
"""
