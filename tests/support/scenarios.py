"""The smallest valid scenario file, which the scenario tests edit into malformed ones."""

GOOD = """title = "t"
duration = 20.0
dt = 0.05
controllers = ["tde"]
[reference]
kind = "step"
at = 1.0
value = 20.0
[[metrics]]
kind = "rms_error"
window = [5, 20]
"""
