"""Studies: a scenario run over many configurations on Dask (engine.py), as a sweep of named
overrides (overrides.py, sweep.py), as the paper's claims over the unknowns the paper does not
give (claims.py, unknowns.py, claims_study.py, report.py, with health.py judging every run), and
as the tuning of a controller's gains (tune.py). Above cosim/ and analysis/: nothing below
imports a study."""
