"""Files: gains as TOML, whole scenarios as JSON, a run's samples as CSV (`formats`), and the
report's static figures (`figures`, matplotlib)."""

from quadsim.files.formats import (
    CSV_COLUMNS,
    FileErrors,
    GainsFile,
    disturbance_from_dict,
    dumps_json,
    gains_file_from_toml,
    gains_from_toml,
    gains_to_toml,
    json_safe,
    load_gains,
    load_gains_file,
    load_scenario,
    result_table,
    save_gains,
    save_scenario,
    scenario_from_dict,
    scenario_from_json,
    scenario_to_dict,
    trajectory_from_dict,
    write_csv,
)

__all__ = [
    "CSV_COLUMNS", "FileErrors", "GainsFile", "disturbance_from_dict", "dumps_json", "gains_file_from_toml",
    "gains_from_toml", "gains_to_toml", "json_safe", "load_gains", "load_gains_file", "load_scenario",
    "result_table", "save_gains", "save_scenario", "scenario_from_dict", "scenario_from_json", "scenario_to_dict",
    "trajectory_from_dict", "write_csv",
]
