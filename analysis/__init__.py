"""Loop analysis with python-control: the plant linearised from its FMU (linearize), the
loops and their stability (loops), and the report of `smarobot analyse` (report)."""
