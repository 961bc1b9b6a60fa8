"""matplotlib for files only: the Agg backend, imported when a plot is drawn (not at CLI start-up)."""


def pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt
