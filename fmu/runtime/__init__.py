"""The shared C runtime of every smarobot FMU (see model.h for its layers).

SOURCES is the one list of C files an FMU is compiled from: the generated model.c and the
runtime's files, in the order of the dependencies (FMI API -> instance and its FMU states -> solver
-> model).
`fmu.build` compiles them; modelDescription.xml lists them in <SourceFiles> (FMI 3:
sources/buildDescription.xml). An FMI 3 FMU has fmi3_api.c in place of fmi2_api.c; the instance
still speaks FMI 2 types, so it carries the FMI 2 headers too (fmi3*.h are vendored here, BSD-2).
"""

from pathlib import Path

FOLDER = Path(__file__).parent
SOURCES = ("fmi2_api.c", "instance.c", "fmu_state.c", "solver.c", "model.c")
FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}


def sources(fmi_version: int = 2) -> tuple:
    """The C files of an FMI 2 or FMI 3 FMU: the same instance, solver and model under either API."""
    return SOURCES if fmi_version == 2 else ("fmi3_api.c",) + SOURCES[1:]
