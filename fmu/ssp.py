"""An SSP 1.0 archive (System Structure and Parameterization) of co-simulation FMUs, wired output to input.

    write_ssp("loop.ssp", "loop", [Component("pi", pi_fmu, {"pi.Kp": 0.8}), Component("lag", lag_fmu, {})],
              [("pi", "u", "lag", "u"), ("lag", "y", "pi", "y")], start_time=0.0, stop_time=5.0, step_size=0.05)

The archive holds SystemStructure.ssd, resources/NAME.fmu (a copy of each FMU) and resources/NAME.ssv
(the parameter set of each component that has parameters, bound to it by a ParameterBinding). The SSD
lists each component's outputs and its connected inputs as Connectors (kind, ssc:Real/Integer/...,
the unit where the FMU gives one, with its SI base-unit exponents under ssd:Units), the Connections and
a DefaultExperiment (startTime, stopTime) carrying the fixed communication step as OSP's annotation.

What the two importers read, measured against fmpy 0.3.32 and libcosimpy 0.0.6 (tests/fmu/test_ssp.py)
and read in libcosim's src/cosim/ssp/ssp_parser.cpp, ssp_loader.cpp and fmpy/ssp/{ssd,simulation}.py:

libcosim (`CosimExecution.from_ssp_file(path)`; path may be the .ssp archive, which it unzips to a
temporary folder, the unzipped folder, or its .ssd file):
  * the step size only from `ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation
    type="com.opensimulationplatform"/osp:Algorithm/osp:FixedStepAlgorithm baseStepSize="..."`
    (namespace http://opensimulationplatform.com/SSP/OSPAnnotations); the startTime too, not stopTime.
    Without it from_ssp_file(path) has no algorithm and crashes the process (a segfault); only
    from_ssp_file(path, step_size=nanoseconds) would run such an archive.
  * baseStepSize is converted by truncation (duration_cast of seconds * 1e9): "0.0157" becomes
    15699999 ns. The value written here is the nearest double that truncates to the intended whole
    number of nanoseconds (0.015700000000000002); the same for startTime.
  * the XML is read with boost property_tree, which knows no namespaces: the prefixes ssd:, ssc:,
    ssv:, osp: are matched literally, so they are fixed here (register_namespace).
  * the first ParameterBinding of each component is applied, names bare (not prefixed with the
    component); a name it cannot apply is only logged as a warning, so write_ssp checks them.
  * Connector types are read (ssc:Real ...), units are not; every Connection is made.
fmpy (`fmpy.ssp.simulation.simulate_ssp(path, stop_time=, step_size=, parameter_set=)`):
  * reads neither the DefaultExperiment (read_ssd does not parse it; stop_time defaults to 1.0 and
    step_size to stop_time / 100) nor the ParameterBindings (read_ssd parses them, simulate_ssp
    applies only its `parameter_set` argument, whose names it wants as "component.variable": a set
    read with read_ssv from this archive must be renamed first).
  * sets every listed input connector before every step, 0.0 at the first step whatever the FMUs'
    initial outputs, and records the values after the step that starts at t in the row of time t;
    its time is a running sum, so it may take one step more (101 rows for 5.0 / 0.05).
  * parses ssd:Units but uses no unit; reads a Connector's name and kind, not its type.
  * wires an input connector that no Connection ends at to the output of the previous input's
    connection (a stale loop variable in get_connections), or fails: so only connected inputs are
    listed; an unconnected input keeps its start value in both importers.
  * validates the SSD and each .ssv against the SSP 1.0 schema it bundles (read_ssd(validate=True)).
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from smarobot.common.files import atomic_write
from smarobot.models.errors import SmarobotError, finite, shown

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
for _prefix, _uri in (("ssd", SSD), ("ssc", SSC), ("ssv", SSV), ("osp", OSP)):
    ET.register_namespace(_prefix, _uri)       # libcosim matches these prefixes literally (see above)

NS = 1_000_000_000                             # libcosim's time unit: the integer nanosecond
NAME = re.compile(r"[A-Za-z0-9_]+\Z")
TYPES = ("Real", "Integer", "Boolean", "String")   # connector types both importers handle
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")


class SspError(SmarobotError, ValueError):
    """The system cannot be written as SSP; the one-line message names the component, connector or file."""


@dataclass(frozen=True)
class Component:
    """One FMU of the system: `name` is its element name in the SSD and its file name resources/NAME.fmu;
    `parameters` (variable name -> float) go to resources/NAME.ssv, bound to the component."""

    name: str
    fmu: Path
    parameters: dict = field(default_factory=dict)


@dataclass(frozen=True)
class _Variable:
    causality: str
    type: str                  # Real, Integer, ... (the element under ScalarVariable)
    unit: str | None


@dataclass(frozen=True)
class _Fmu:
    variables: dict            # name -> _Variable, in modelDescription order
    units: dict                # unit name -> {base unit attribute: value}


def _tag(ns: str, name: str) -> str:
    return f"{{{ns}}}{name}"


def _read_fmu(c: Component) -> _Fmu:
    """The variables and unit definitions of a component's FMU, which must be an FMI 2.0 co-simulation FMU."""
    where = f"component {c.name!r}: FMU {str(c.fmu)!r}"
    try:
        with zipfile.ZipFile(c.fmu) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
    except (OSError, zipfile.BadZipFile, KeyError, ET.ParseError) as e:
        raise SspError(f"{where}: expected an FMU archive with a modelDescription.xml "
                       f"({type(e).__name__}: {e})") from None
    cs = root.find("CoSimulation") is not None
    if root.get("fmiVersion") != "2.0" or not cs:
        raise SspError(f"{where}: expected an FMI 2.0 CoSimulation FMU, got fmiVersion "
                       f"{root.get('fmiVersion')!r}{'' if cs else ' without CoSimulation'}")
    variables = {}
    for sv in root.iter("ScalarVariable"):
        kind = next(iter(sv), None)
        variables[sv.get("name")] = _Variable(sv.get("causality", "local"), kind.tag if kind is not None else "",
                                              kind.get("unit") if kind is not None else None)
    units = {}
    for u in root.iterfind("UnitDefinitions/Unit"):
        base = u.find("BaseUnit")
        units[u.get("name")] = {k: base.get(k) for k in BASE_UNITS if base is not None and base.get(k) is not None}
    return _Fmu(variables, units)


def _nanoseconds(value: float, what: str) -> tuple[int, str]:
    """`value` seconds as libcosim's whole nanoseconds, and the decimal to write so that libcosim's
    truncating conversion (seconds * 1e9, then towards zero) lands on them, not one below."""
    value = float(value)
    n = round(value * NS)
    if abs(value * NS - n) > max(1e-3, 8 * math.ulp(value * NS)):
        raise SspError(f"{what} {shown(value)}: expected a whole number of nanoseconds (libcosim's time unit)")
    x = value
    while math.trunc(x * NS) != n:         # a few ulps at most, away from zero
        x = math.nextafter(x, math.copysign(math.inf, value))
    return n, repr(x)


def _check(name, components, connections, start_time, stop_time, step_size) -> dict:
    """Every refusal, before anything is written; the FMUs' descriptions by component name."""
    if not isinstance(name, str) or not name.strip() or not name.isprintable():
        raise SspError(f"system name {shown(name)}: expected a non-empty printable string")
    for what, v in (("start_time", start_time), ("stop_time", stop_time), ("step_size", step_size)):
        if not finite(v):
            raise SspError(f"{what} {shown(v)}: expected a finite number")
    if not start_time < stop_time:        # a negative start is a pre-roll (cosim/ssp.py)
        raise SspError(f"start_time {start_time!r}, stop_time {stop_time!r}: expected start_time < stop_time")
    if not step_size > 0:
        raise SspError(f"step_size {step_size!r}: expected a positive number")
    steps = (stop_time - start_time) / step_size
    if round(steps) < 1 or abs(round(steps) * step_size - (stop_time - start_time)) > 1e-9 * (stop_time - start_time):
        raise SspError(f"step_size {step_size!r}: expected it to divide stop_time - start_time = "
                       f"{stop_time - start_time!r} into whole steps (within 1e-9 relative); it gives {steps!r} steps")
    if _nanoseconds(step_size, "step_size")[0] < 1:
        raise SspError(f"step_size {step_size!r}: expected at least one nanosecond (libcosim's time unit)")
    _nanoseconds(start_time, "start_time")

    fmus = {}
    for c in components:
        if not isinstance(c, Component):
            raise SspError(f"component {shown(c)}: expected a smarobot.fmu.ssp.Component")
        if not isinstance(c.name, str) or not NAME.match(c.name):
            raise SspError(f"component name {shown(c.name)}: expected letters, digits and underscores "
                           "(it is the file name resources/NAME.fmu)")
        if c.name in fmus:
            raise SspError(f"component name {c.name!r}: expected unique names, it is given twice")
        fmus[c.name] = fmu = _read_fmu(c)
        if not isinstance(c.parameters, dict):
            raise SspError(f"component {c.name!r}: parameters {shown(c.parameters)}: expected a dict name -> float")
        for p, value in c.parameters.items():
            v = fmu.variables.get(p)
            if v is None or v.causality != "parameter" or v.type != "Real":
                got = "not in its modelDescription" if v is None else f"a {v.causality} {v.type}"
                raise SspError(f"component {c.name!r}: parameter {shown(p)}: expected a Real variable of causality "
                               f"parameter in {Path(c.fmu).name}, it is {got}")
            if not finite(value):
                raise SspError(f"component {c.name!r}: parameter {p!r} = {shown(value)}: expected a finite number")
    if not fmus:
        raise SspError(f"system {name!r}: expected at least one component")

    driven = {}
    for conn in connections:
        if not (isinstance(conn, tuple) and len(conn) == 4 and all(isinstance(s, str) for s in conn)):
            raise SspError(f"connection {shown(conn)}: expected (component, output, component, input) strings")
        a, out, b, inp = conn
        ends = []
        for comp, var, causality in ((a, out, "output"), (b, inp, "input")):
            if comp not in fmus:
                raise SspError(f"connection {a}.{out} -> {b}.{inp}: no component {comp!r} "
                               f"(expected one of {', '.join(sorted(fmus))})")
            v = fmus[comp].variables.get(var)
            if v is None:
                raise SspError(f"connection {a}.{out} -> {b}.{inp}: component {comp!r} has no variable {var!r}")
            if v.causality != causality:
                raise SspError(f"connection {a}.{out} -> {b}.{inp}: {comp}.{var} is {v.causality}, expected "
                               f"{causality} (a connection goes from an output to an input)")
            if v.type not in TYPES:
                raise SspError(f"connection {a}.{out} -> {b}.{inp}: {comp}.{var} is {v.type}, expected one of "
                               f"{', '.join(TYPES)}")
            ends.append(v)
        if ends[0].type != ends[1].type:
            raise SspError(f"connection {a}.{out} -> {b}.{inp}: expected the same type at both ends, "
                           f"got {ends[0].type} -> {ends[1].type}")
        if (b, inp) in driven:
            raise SspError(f"connection {a}.{out} -> {b}.{inp}: input {b}.{inp} is already connected "
                           f"from {'.'.join(driven[b, inp])}; expected each input connected at most once")
        driven[b, inp] = (a, out)
    return fmus


def _ssd(name, description, components, fmus, connections, start_time, stop_time, step_size) -> ET.Element:
    root = ET.Element(_tag(SSD, "SystemStructureDescription"), name=name, version="1.0")
    system = ET.SubElement(root, _tag(SSD, "System"), name=name)
    if description:
        system.set("description", description)
    elements = ET.SubElement(system, _tag(SSD, "Elements"))
    connected = {(b, inp) for _, _, b, inp in connections}
    used_units = {}
    for c in components:
        comp = ET.SubElement(elements, _tag(SSD, "Component"), name=c.name, type="application/x-fmu-sharedlibrary",
                             source=f"resources/{c.name}.fmu")
        fmu = fmus[c.name]
        listed = [(n, v) for n, v in fmu.variables.items() if v.type in TYPES and
                  (v.causality == "output" or (v.causality == "input" and (c.name, n) in connected))]
        if listed:
            connectors = ET.SubElement(comp, _tag(SSD, "Connectors"))
            for n, v in listed:
                connector = ET.SubElement(connectors, _tag(SSD, "Connector"), name=n, kind=v.causality)
                kind = ET.SubElement(connector, _tag(SSC, v.type))
                # a unit is referenced only where it can also be defined (ssd:Units needs its base units)
                if v.type == "Real" and v.unit is not None and v.unit in fmu.units:
                    if used_units.setdefault(v.unit, fmu.units[v.unit]) != fmu.units[v.unit]:
                        raise SspError(f"component {c.name!r}: unit {v.unit!r} of {n!r}: expected the same definition "
                                       f"as in the other FMUs, got {fmu.units[v.unit]} vs {used_units[v.unit]}")
                    kind.set("unit", v.unit)
        if c.parameters:
            bindings = ET.SubElement(comp, _tag(SSD, "ParameterBindings"))
            ET.SubElement(bindings, _tag(SSD, "ParameterBinding"), type="application/x-ssp-parameter-set",
                          source=f"resources/{c.name}.ssv")
    if connections:
        conns = ET.SubElement(system, _tag(SSD, "Connections"))
        for a, out, b, inp in connections:
            ET.SubElement(conns, _tag(SSD, "Connection"), startElement=a, startConnector=out, endElement=b,
                          endConnector=inp)
    if used_units:
        units = ET.SubElement(root, _tag(SSD, "Units"))
        for u, base in sorted(used_units.items()):
            ET.SubElement(ET.SubElement(units, _tag(SSC, "Unit"), name=u), _tag(SSC, "BaseUnit"), base)
    experiment = ET.SubElement(root, _tag(SSD, "DefaultExperiment"), startTime=_nanoseconds(start_time, "")[1],
                               stopTime=repr(float(stop_time)))
    annotation = ET.SubElement(ET.SubElement(experiment, _tag(SSD, "Annotations")), _tag(SSC, "Annotation"),
                               type="com.opensimulationplatform")
    ET.SubElement(ET.SubElement(annotation, _tag(OSP, "Algorithm")), _tag(OSP, "FixedStepAlgorithm"),
                  baseStepSize=_nanoseconds(step_size, "")[1])
    return root


def _ssv(c: Component) -> ET.Element:
    root = ET.Element(_tag(SSV, "ParameterSet"), version="1.0", name=c.name)   # libcosim requires the name
    params = ET.SubElement(root, _tag(SSV, "Parameters"))
    for p, value in c.parameters.items():
        parameter = ET.SubElement(params, _tag(SSV, "Parameter"), name=p)
        ET.SubElement(parameter, _tag(SSV, "Real"), value=repr(float(value)))
    return root


def _xml(root: ET.Element) -> bytes:
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def write_ssp(path, name: str, components, connections, start_time: float, stop_time: float, step_size: float,
              description: str = "") -> Path:
    """Write the SSP archive `path` (*.ssp) of `components` (a list of Component) joined by `connections`
    ((component, output, component, input) tuples) with a fixed communication step; the archive appears
    whole or not at all. Raises SspError naming what is wrong. Returns the path."""
    path = Path(path)
    if path.suffix != ".ssp":
        raise SspError(f"path {str(path)!r}: expected a file name ending in .ssp")
    components, connections = list(components), [tuple(c) if isinstance(c, list) else c for c in connections]
    if not isinstance(description, str) or not description.replace("\n", " ").isprintable():
        # XML 1.0 cannot hold control characters
        raise SspError(f"description {shown(description)}: expected printable text")
    fmus = _check(name, components, connections, start_time, stop_time, step_size)
    ssd = _xml(_ssd(name, description, components, fmus, connections, start_time, stop_time, step_size))
    if not path.parent.is_dir() or path.is_dir():
        raise SspError(f"path {str(path)!r}: expected a file name in an existing folder")
    with atomic_write(path, "wb") as f, zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        for c in components:
            z.write(c.fmu, f"resources/{c.name}.fmu", compress_type=zipfile.ZIP_STORED)   # already compressed
            if c.parameters:
                z.writestr(f"resources/{c.name}.ssv", _xml(_ssv(c)))
    return path
