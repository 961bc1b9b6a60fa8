"""The shared C runtime of every smarobot FMU (see model.h for its layers).

SOURCES is the one list of C files an FMU is compiled from: the generated model.c and the
runtime's files, in the order of the dependencies (FMI API -> instance -> solver -> model).
`fmu.build` compiles them; modelDescription.xml lists them in <SourceFiles>.
"""

from pathlib import Path

FOLDER = Path(__file__).parent
SOURCES = ("fmi2_api.c", "instance.c", "solver.c", "model.c")
