"""Result directories: written atomically, never silently overwritten, read back.

``store`` is the directory mechanics (atomic write, marker, CSV and JSON text, load);
``writing`` the files of ``simulate`` and ``optimise`` results.
"""
from vaultopt.results.store import (MARKER, Result, ResultError, csv_text, dumps_json,
                                    load_result, read_csv, versions, write_result_dir)
from vaultopt.results.writing import (init_from_result, optimisation_solution,
                                      simulation_summary, trajectory_columns, write_optimisation,
                                      write_simulation)

__all__ = ["MARKER", "Result", "ResultError", "csv_text", "dumps_json", "load_result",
           "read_csv", "versions", "write_result_dir", "init_from_result",
           "optimisation_solution", "simulation_summary", "trajectory_columns",
           "write_optimisation", "write_simulation"]
