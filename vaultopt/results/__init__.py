"""Result directories: written atomically, never silently overwritten, read back.

``store`` is the directory mechanics (the output-directory rule, atomic write, marker, CSV and
JSON text, load); ``writing`` the files of ``simulate`` and ``optimise`` results and their
replay. The files are described in docs/results-format.md.
"""
from vaultopt.results.store import (KINDS, MARKER, Result, ResultError, abandon_writes,
                                    check_out_dir, code_version, csv_text, dumps_json,
                                    load_result, read_csv, versions, write_result_dir, written)
from vaultopt.results.writing import (check_torques_origin, init_from_result, input_files,
                                      optimisation_solution, pole_dict, replay,
                                      simulation_summary, trajectory_columns, write_optimisation,
                                      write_simulation)

__all__ = ["KINDS", "MARKER", "Result", "ResultError", "abandon_writes", "check_out_dir",
           "code_version", "csv_text", "dumps_json", "load_result", "read_csv", "versions",
           "write_result_dir", "written", "check_torques_origin", "init_from_result",
           "input_files", "optimisation_solution", "pole_dict", "replay", "simulation_summary",
           "trajectory_columns", "write_optimisation", "write_simulation"]
