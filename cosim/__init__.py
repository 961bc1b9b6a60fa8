"""Co-simulation: an FMU through fmpy (plant), the master that steps FMUs and Python blocks
by signal name (master), scenario files (scenario), the runner that assembles a paper
experiment's loop (runner) with its metrics, calibration and build caches, and the result
files (results)."""
