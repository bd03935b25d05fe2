"""Files: parameter files (TOML), measured data (Table 3, a user's torque trace), and the one
safe-write path every output goes through."""
