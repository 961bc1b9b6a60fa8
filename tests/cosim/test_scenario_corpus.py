"""A corpus of malformed scenario files, run in-process through the command line: every one
ends with exit status 1 (2 for usage errors), exactly one line on stderr that names the file
and the key path, and nothing written (no output folder: nothing ran)."""

import os
import zipfile

import pytest

from smarobot.tools.cli import main
from support.scenarios import GOOD



def edit(old, new, base=GOOD):
    assert old in base, old
    return base.replace(old, new, 1)


def top(line):
    """A top-level key (before the first table)."""
    return line + "\n" + GOOD


def add(text):
    """Tables appended after the metrics."""
    return GOOD + "\n" + text + "\n"


def ref(text):
    return edit('kind = "step"\nat = 1.0\nvalue = 20.0', text)


def ef(text):
    """The estimated-force controller (which has the SMA-3 model as estimator) and `text` appended."""
    return add(text).replace('["tde"]', '["estimated_force"]')


# (id, file content: str, bytes or callable(tmp_path) -> path, key path named, fragment of the message)
CASES = [
    # the file itself
    ("directory", lambda d: _mkdir(d / "s.toml"), None, "is a directory"),
    ("missing-file", lambda d: d / "nope.toml", None, "no such scenario file"),
    ("fifo", lambda d: _fifo(d / "s.toml"), None, "is not a regular file"),
    ("dev-null", lambda d: _link(d / "s.toml", "/dev/null"), None, "is not a regular file"),
    ("binary", bytes(range(256)) * 8, None, "not UTF-8 TOML"),
    ("latin-1", 'title = "caf\u00e9"\n'.encode("latin-1") + GOOD.encode(), None, "not UTF-8 TOML (byte 0xe9"),
    ("utf-16", GOOD.encode("utf-16"), None, "is UTF-16 text, not UTF-8 TOML"),
    ("utf-16-no-bom", GOOD.encode("utf-16-le"), None, "not valid TOML"),
    ("nul-byte", GOOD.encode() + b"\x00\n", None, "not valid TOML"),
    ("too-large", "#" * (1 << 20) + "\n" + GOOD, None, "larger than 1024 KiB"),
    ("nested-arrays", "x = " + "[" * 5000 + "]" * 5000 + "\n", None, "nested too deeply"),
    ("nested-tables", "x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n", None, "nested too deeply"),
    ("duplicate-key", edit("duration = 20.0", "duration = 20.0\nduration = 30.0"), None, "not valid TOML"),
    ("empty", "", "duration", "missing key"),
    # top-level keys
    ("unknown-key", top("speed = 3"), "speed", "unknown key"),
    ("missing-dt", edit("dt = 0.05\n", ""), "dt", "missing key"),
    ("missing-controllers", edit('controllers = ["tde"]\n', ""), "controllers", "missing key"),
    ("missing-reference", GOOD.split("[reference]")[0], "reference", "missing key"),
    ("duration-string", edit("duration = 20.0", 'duration = "long"'), "duration", "a finite number"),
    ("duration-bool", edit("duration = 20.0", "duration = true"), "duration", "a finite number"),
    ("duration-negative", edit("duration = 20.0", "duration = -20.0"), "duration", "a positive number"),
    ("duration-nan", edit("duration = 20.0", "duration = nan"), "duration", "a finite number"),
    ("duration-inf", edit("duration = 20.0", "duration = inf"), "duration", "a finite number"),
    ("duration-date", edit("duration = 20.0", "duration = 1979-05-27"), "duration", "a finite number"),
    ("dt-zero", edit("dt = 0.05", "dt = 0"), "dt", "a positive number"),
    ("dt-longer-than-duration", edit("dt = 0.05", "dt = 30.0"), "dt", "not longer than the duration"),
    ("dt-does-not-divide", edit("duration = 20.0\ndt = 0.05", "duration = 10.0\ndt = 0.3").replace(
        "window = [5, 20]", "window = [5, 10]"), "dt", "divides the duration"),
    ("steps-budget", edit("duration = 20.0\ndt = 0.05", "duration = 1e9\ndt = 1.0"), "duration",
     "steps of dt"),
    ("values-budget", edit("duration = 20.0\ndt = 0.05", "duration = 2e6\ndt = 0.05"), "duration",
     "recorded values"),
    ("seed-negative", top("seed = -1"), "seed", "a non-negative integer"),
    ("seed-float", top("seed = 1.5"), "seed", "a non-negative integer"),
    ("seed-beyond-the-fmu-range", top("seed = 1099511627776"), "seed", "flex.seed"),
    ("controllers-empty", edit('["tde"]', "[]"), "controllers", "a non-empty list"),
    ("controllers-string", edit('["tde"]', '"tde"'), "controllers", "a non-empty list"),
    ("controllers-unknown", edit('["tde"]', '["lqr"]'), "controllers[0]", "one of estimated_force"),
    ("controllers-twice", edit('["tde"]', '["tde", "tde"]'), "controllers[1]", "each controller once"),
    ("title-not-a-string", edit('title = "t"', "title = 3"), "title", "a string"),
    ("title-two-lines", edit('title = "t"', 'title = "a\\nb"'), "title", "a one-line string"),
    ("figure-number", top("figure = 9"), "figure", "a string"),
    # [plant]
    ("plant-not-a-table", top('plant = "SoftRobot"'), "plant", "a table"),
    ("plant-unknown-key", add('[plant]\nmodel = "x"'), "plant.model", "unknown key"),
    ("plant-fmu-unknown", add('[plant]\nfmu = "NoSuchModel"'), "plant.fmu", "a catalog diagram"),
    ("plant-fmu-directory", lambda d: _with_dir(d, add('[plant]\nfmu = "{d}/dir.fmu"')), "plant.fmu", "a directory"),
    ("plant-fmu-not-a-zip", lambda d: _with_file(d, "bad.fmu", b"not a zip", add('[plant]\nfmu = "{f}"')),
     "plant.fmu", "not a zip archive"),
    ("plant-fmu-zip-not-fmu", lambda d: _with_zip(d, add('[plant]\nfmu = "{f}"')), "plant.fmu",
     "not a valid FMI 2.0 FMU"),
    ("plant-fmu-10001-entries", lambda d: _with_entries(d, 10001, add('[plant]\nfmu = "{f}"')), "plant.fmu",
     "entries, above the limit of 10000 for an FMU"),
    ("fmus-fmu-10001-entries", lambda d: _with_entries(d, 10001, add('[[fmus]]\nname = "f"\nfmu = "{f}"')),
     "fmus[0].fmu", "entries, above the limit of 10000 for an FMU"),
    ("plant-without-the-sensor", lambda d, lag: add(f'[plant]\nfmu = "{lag}"'), "wiring",
     "reads signal 'V_sensor', which nothing produces"),
    ("plant-without-the-pwm-driver", lambda d, lag: add(f'[plant]\nfmu = "{lag}"').replace('["tde"]', '["pi"]'),
     "plant.fmu", "expected a plant with the variable 'driver.mode'"),
    ("plant-without-eq10", lambda d, lag: add(f'[plant]\nfmu = "{lag}"\n[stiffness]\nkind = "closed_loop"\n'
                                              f'segments = [[1, 5, "700"]]\n[[metrics]]\nkind = "stiffness_error"\n'
                                              f'window = [1, 2]'), "metrics", "stiffness_error needs"),
    ("plant-parameter-unknown", add('[plant]\nparameters = { "flex.nope" = 1 }'), "plant.parameters.flex.nope",
     "expected a variable of SoftRobot.fmu"),
    ("plant-parameter-out-of-range", add('[plant]\nparameters = { "flex.adc_bits" = 99 }'),
     "plant.parameters.flex.adc_bits", "[0, 24]"),
    ("plant-parameter-huge", add('[plant]\nparameters = { "stiffness_heat.drive" = 1e308 }'),
     "plant.parameters.stiffness_heat.drive", "the range SoftRobot.fmu declares"),
    ("plant-parameter-string", add('[plant]\nparameters = { "flex.adc_bits" = "12" }'),
     "plant.parameters.flex.adc_bits", "a finite number"),
    ("plant-parameter-output", add('[plant]\nparameters = { "x" = 1 }'), "plant.parameters.x",
     "takes no start value"),
    ("plant-parameter-key-with-newline", add('[plant]\nparameters = { "a\\nb" = 1 }'),
     'plant.parameters."a\\nb"', "expected a variable"),
    # [reference]
    ("reference-kind-unknown", ref('kind = "ramp"'), "reference.kind", "one of step, square, sine, expr"),
    ("reference-kind-missing", ref("at = 1.0"), "reference.kind", "missing key"),
    ("reference-key-of-another-kind", ref('kind = "step"\nsegments = [[0, 1, 2]]'), "reference.segments",
     "unknown key"),
    ("reference-value-1e308", ref('kind = "step"\nvalue = 1e308'), "reference.value", "working range"),
    ("reference-value-negative", ref('kind = "step"\nvalue = -5.0'), "reference.value", "working range [0,"),
    ("reference-initial-out-of-range", ref('kind = "step"\ninitial = 500.0'), "reference.initial", "working range"),
    ("reference-at-after-the-run", ref('kind = "step"\nat = 50.0'), "reference.at", "a time inside the run"),
    ("square-no-segments", ref('kind = "square"'), "reference.segments", "a non-empty list"),
    ("square-row-width", ref('kind = "square"\nsegments = [[1, 2]]'), "reference.segments[0]", "a row of 3 values"),
    ("square-row-reversed", ref('kind = "square"\nsegments = [[5, 2, 10]]'), "reference.segments[0]",
     "0 <= start < stop"),
    ("square-cell-string", ref('kind = "square"\nsegments = [[1, 2, "x"]]'), "reference.segments[0][2]",
     "a finite number"),
    ("square-level-out-of-range", ref('kind = "square"\nsegments = [[1, 2, 80]]'), "reference.segments[0][2]",
     "working range"),
    ("sine-above-nyquist", ref('kind = "sine"\nsegments = [[1, 20, 30, 10, 50]]'), "reference.segments[0][4]",
     "Nyquist"),
    ("sine-out-of-range", ref('kind = "sine"\nsegments = [[1, 20, 60, 20, 0.1]]'), "reference.segments[0]",
     "offset + amplitude"),
    ("expr-missing", ref('kind = "expr"'), "reference.expr", "a formula in t"),
    ("expr-syntax", ref('kind = "expr"\nexpr = "1 +"'), "reference.expr", "cannot parse"),
    ("expr-code", ref('kind = "expr"\nexpr = "__import__(\'os\')"'), "reference.expr", "is not allowed"),
    ("expr-pole", ref('kind = "expr"\nexpr = "1/(t-5)"'), "reference.expr", "at t = 5 s"),
    ("expr-overflow", ref('kind = "expr"\nexpr = "exp(exp(exp(t)))"'), "reference.expr", "is not a finite number at t"),
    ("expr-complex", ref('kind = "expr"\nexpr = "sqrt(t - 10)"'), "reference.expr", "at t = 0 s"),
    ("expr-out-of-range", ref('kind = "expr"\nexpr = "30 + 5*t"'), "reference.expr", "got 70 at t = 8 s"),
    ("expr-derivative-infinite", ref('kind = "expr"\nexpr = "10 + sqrt(t)"'), "reference.expr",
     "the first derivative of"),
    ("expr-too-long", ref('kind = "expr"\nexpr = "' + "+".join(["t"] * 600) + '"'), "reference.expr",
     "characters long"),
    ("expr-too-deep", ref('kind = "expr"\nexpr = "' + "sin(" * 40 + "t" + ")" * 40 + '"'), "reference.expr",
     "nested too deeply"),
    ("expr-huge-constant", ref('kind = "expr"\nexpr = "1e300*t"'), "reference.expr", "too large"),
    # the cost of a formula: its size, its two derivatives' (estimated before SymPy takes them), the grid
    ("expr-max-of-30", ref('kind = "expr"\nexpr = "20 + max(' + ", ".join(f"sin({i}*t)" for i in range(30)) + ')"'),
     "reference.expr", "has a min or max of 30 arguments (at most 8 in one call)"),
    ("expr-min-of-30", ref('kind = "expr"\nexpr = "40 + min(' + ", ".join(f"cos({i}*t)" for i in range(30)) + ')"'),
     "reference.expr", "min or max of 30 arguments"),
    ("expr-13-ramps", ref('kind = "expr"\nexpr = "20 + ' + " + ".join(f"min(max(t - {i}, 0), 1)" for i in range(13))
                          + '"'), "reference.expr", "gives min and max 52 arguments in all (at most 24)"),
    ("expr-nested-max", ref('kind = "expr"\nexpr = "' + "20 + " + "max(" * 29 + "sin(t)" + "".join(f", sin({i}*t))" for i in range(2, 31))
                            + '"'), "reference.expr", "arguments in all"),
    ("expr-product-of-30", ref('kind = "expr"\nexpr = "30 + ' + "*".join(f"sin({i}*t)" for i in range(1, 31)) + '"'),
     "reference.expr", "second derivative"),
    ("expr-product-of-sums", ref('kind = "expr"\nexpr = "30 + ' + "*".join(f"(1+sin({i}*t))" for i in range(1, 25))
                                 + '"'), "reference.expr", "at most 5000"),
    ("expr-on-a-long-grid", edit("duration = 20.0", "duration = 400000.0", ref(
        'kind = "expr"\nexpr = "20 + max(sin(t), sin(2*t), sin(3*t), sin(4*t), sin(5*t), sin(6*t))"')),
     "reference.expr", "node evaluations (at most 2e+09)"),
    # the cost of the tables: rows counted before any is read, formulas' nodes together
    ("square-20000-segments", ref('kind = "square"\nsegments = [' + ", ".join(
        f"[{i * 0.001:.3f}, {(i + 1) * 0.001:.3f}, {20 + i % 2 * 10}]" for i in range(20000)) + "]"),
     "reference.segments", "at most 200 rows"),
    ("sine-201-segments", ref('kind = "sine"\nsegments = [' + ", ".join(
        f"[{i * 0.05:.2f}, {(i + 1) * 0.05:.2f}, 30, 1, 0.1]" for i in range(201)) + "]"),
     "reference.segments", "got 201 rows"),
    ("pulses-201", add('[stiffness]\nkind = "open_loop"\npulses = [' + ", ".join(
        f"[{i * 0.05:.2f}, {(i + 1) * 0.05:.2f}, 1.0]" for i in range(201)) + "]"), "stiffness.pulses", "got 201 rows"),
    ("stiffness-segments-201", add('[stiffness]\nkind = "closed_loop"\nsegments = [' + ", ".join(
        f'[{i * 0.05:.2f}, {(i + 1) * 0.05:.2f}, "700"]' for i in range(201)) + "]"), "stiffness.segments",
     "got 201 rows"),
    ("rows-together", ref('kind = "square"\nsegments = [' + ", ".join(
        f"[{i * 0.05:.2f}, {(i + 1) * 0.05:.2f}, 30]" for i in range(150)) + "]") +
     '[stiffness]\nkind = "open_loop"\npulses = [' + ", ".join(
        f"[{i * 0.05:.2f}, {(i + 1) * 0.05:.2f}, 1.0]" for i in range(100)) + "]\n", "stiffness.pulses",
     "150 + 100 = 250"),
    ("stiffness-formulas-together", add('[stiffness]\nkind = "closed_loop"\nsegments = [' + ", ".join(
        f'[{i}, {i + 1}, "700 + ' + "+".join("(" + "+".join(f"sin({4 * g + k}*t)" for k in range(1, 5)) + ")"
                                             for g in range(20)) + '"]' for i in range(18)) + "]"),
     "stiffness.segments", "nodes together"),
    ("controllers-33", edit('["tde"]', "[" + ", ".join(f'"c.py:C{i}"' for i in range(33)) + "]"), "controllers",
     "at most 32 entries, got 33"),
    ("metrics-101", GOOD + "".join(f'[[metrics]]\nkind = "rms_error"\nwindow = [5, 20]\nname = "m{i}"\n'
                                   for i in range(101)), "metrics", "at most 100 entries"),
    ("fmus-17", GOOD + "".join(f'[[fmus]]\nname = "f{i}"\nfmu = "FirstOrderLag"\n' for i in range(17)), "fmus",
     "at most 16 entries"),
    ("stiffness-formula-too-long", add('[stiffness]\nkind = "closed_loop"\nsegments = [[1, 5, "700 + ' +
                                       "*".join(f"sin({i}*t)" for i in range(1, 120)) + '"]]'),
     "stiffness.segments[0][2]", "characters long"),
    # [stiffness]
    ("stiffness-kind-unknown", add('[stiffness]\nkind = "warm"'), "stiffness.kind", "one of none"),
    ("stiffness-not-a-table", top('stiffness = "none"'), "stiffness", "a table"),
    ("stiffness-key-of-another-kind", add('[stiffness]\nkind = "none"\npulses = [[1, 2, 1]]'), "stiffness.pulses",
     "unknown key"),
    ("pulses-missing", add('[stiffness]\nkind = "open_loop"'), "stiffness.pulses", "a non-empty list"),
    ("pulse-current-out-of-range", add('[stiffness]\nkind = "open_loop"\npulses = [[1, 2, 5.0]]'),
     "stiffness.pulses[0][2]", "[0, 3] A"),
    ("stiffness-formula-pole", add('[stiffness]\nkind = "closed_loop"\nsegments = [[1, 5, "700/(t-2)"]]'),
     "stiffness.segments[0][2]", "at t = 2 s"),
    ("stiffness-formula-negative", add('[stiffness]\nkind = "closed_loop"\nsegments = [[1, 5, "-5"]]'),
     "stiffness.segments[0][2]", "a positive stiffness"),
    ("stiffness-formula-number", add('[stiffness]\nkind = "closed_loop"\nsegments = [[1, 5, 700]]'),
     "stiffness.segments[0][2]", "a formula in t"),
    ("stiffness-initial-negative", add('[stiffness]\nkind = "closed_loop"\ninitial = -1.0\n'
                                       'segments = [[1, 5, "700"]]'), "stiffness.initial", "a positive number"),
    # [controller.*]
    ("controller-section-unknown", add("[controller.lqr]\nK = 1.0"), "controller.lqr", "unknown key"),
    ("controller-not-a-table", add("[controller]\ntde = 1.0"), "controller.tde", "a table"),
    ("controller-B-1e308", add("[controller.tde]\nB = 1e308"), "controller.tde.B", "magnitude at most"),
    ("controller-B-nan", add("[controller.tde]\nB = nan"), "controller.tde.B", "expected a finite number"),
    ("controller-B-string", add('[controller.tde]\nB = "big"'), "controller.tde", "expected a finite number"),
    ("controller-parameter-unknown", add("[controller.tde]\nBB = 1.0"), "controller.tde", "has no parameter 'BB'"),
    ("controller-dt", add("[controller.tde]\ndt = 1.0"), "controller.tde.dt", "the scenario's dt"),
    ("controller-element-huge", ef("[controller.estimated_force]\nD_e_0 = 1e300"),
     "controller.estimated_force.D_e_0", "magnitude at most"),
    ("reader-degenerate", add("[controller.reader]\nV_max = 2.66"), "controller.reader", "V_min and V_max"),
    ("estimator-unknown-variable", ef('[controller.estimator]\n"nope.a1" = 1.0'), "controller.estimator.nope.a1",
     "expected a variable of StiffnessModel.fmu"),
    ("estimator-out-of-range", ef('[controller.estimator]\n"stiffness_heat.drive" = 7.0'),
     "controller.estimator.stiffness_heat.drive", "[0, 1]"),
    # configuration that does nothing, and bounds that contradict each other or the physics
    ("estimator-table-without-estimator", add('[controller.estimator]\n"nope.a1" = 1.0'), "controller.estimator",
     "this loop has no estimator"),
    ("estimator-mismatch-without-estimator", add("[controller.estimator]\nmismatch = 0.5"), "controller.estimator",
     "the table would change nothing"),
    ("estimator-table-in-closed-loop", ef('[stiffness]\nkind = "closed_loop"\nsegments = [[1, 5, "700"]]\n'
                                          '[controller.estimator]\nmismatch = 0.5'), "controller.estimator",
     "no estimator"),
    ("stiffness-table-in-open-loop", add("[controller.stiffness_controller]\nV_max = 4.0"), "controller.stiffness_controller",
     "this loop has no stiffness_controller block"),
    ("self-sensing-table-without-stiffness", add("[controller.self_sensing]\ntau = 2.0"), "controller.self_sensing",
     "no self_sensing block"),
    ("fmus-input-reads-nothing", lambda d, lag: add(f'[[fmus]]\nname = "f"\nfmu = "{lag}"\ninputs = {{ u = "nope" }}'),
     "fmus[0].inputs.u", "expected a signal the loop produces (with tde), got 'nope'"),
    ("controller-output-drives-nothing", add('[wiring]\n"controller.V_sma2" = "V_nowhere"'), "controllers[0]",
     "tde's output 'V_sma2' (signal 'V_nowhere') drives nothing"),
    ("controller-output-renamed-for-pi", add('[wiring]\n"controller.PWM_sma2" = "pwm"').replace('["tde"]', '["pi"]'),
     "controllers[0]", "drives nothing"),
    ("V_max-negative", add("[controller.tde]\nV_max = -100"), "controller.tde", "below its declared minimum 0"),
    ("V_min-negative", ef("[controller.estimated_force]\nV_min = -1.0"), "controller.estimated_force",
     "V_min': value -1 is below its declared minimum 0"),
    ("V_max-below-V_min", add("[controller.tde]\nV_min = 3.0\nV_max = 2.0"), "controller.tde",
     "V_max = 2 is below V_min = 3 (the bounds contradict each other"),
    ("V_max-below-V_min-ef", ef("[controller.estimated_force]\nV_min = 5.5\nV_max = 1.0"),
     "controller.estimated_force", "V_max = 1 is below V_min = 5.5"),
    ("stiffness-V_max-negative", add('[stiffness]\nkind = "closed_loop"\nsegments = [[1, 5, "700"]]\n'
                                     '[controller.stiffness_controller]\nV_max = -1.0'), "controller.stiffness_controller",
     "below its declared minimum 0"),
    ("pwm-max-zero", add("[controller.pi]\npwm_max = 0").replace('["tde"]', '["pi"]'), "controller.pi",
     "below its declared minimum 1"),
    # [[metrics]]
    ("metrics-a-table", edit("[[metrics]]", "[metrics]"), "metrics", "a list"),
    ("metric-kind-unknown", edit('kind = "rms_error"', 'kind = "mean_error"'), "metrics[0].kind", "one of rms_error"),
    ("metric-window-missing", edit("window = [5, 20]\n", ""), "metrics[0].window", "missing key"),
    ("metric-window-outside", edit("window = [5, 20]", "window = [5, 900]"), "metrics[0].window",
     "inside the run"),
    ("metric-window-reversed", edit("window = [5, 20]", "window = [9, 5]"), "metrics[0].window", "start < stop"),
    ("metric-window-no-sample", edit("window = [5, 20]", "window = [5.01, 5.02]"), "metrics[0].window",
     "at least one sample"),
    ("metric-paper-unknown-controller", add('[[metrics]]\nkind = "rms_error"\nwindow = [1, 2]\npaper = { lqr = 1 }'),
     "metrics[1].paper.lqr", "unknown key"),
    ("metric-paper-of-a-controller-not-run", add('[[metrics]]\nkind = "rms_error"\nwindow = [1, 2]\npaper = { pi = 1 }'),
     "metrics[1].paper.pi", "one of the keys tde (unknown key)"),
    ("metric-paper-not-a-pair", add('[[metrics]]\nkind = "max_min_error"\nwindow = [1, 2]\npaper = { tde = 1 }'),
     "metrics[1].paper.tde", "[max, min]"),
    ("metric-names-twice", add('[[metrics]]\nkind = "rms_error"\nwindow = [5, 20]'), "metrics[1].name",
     "a name no other metric has"),
    ("metric-stiffness-error-open-loop", add('[[metrics]]\nkind = "stiffness_error"\nwindow = [1, 2]'),
     "metrics[1].kind", "closed_loop"),
    ("metric-tolerance-zero", add('[[metrics]]\nkind = "settling_time"\nwindow = [1, 2]\ntolerance = 0'),
     "metrics[1].tolerance", "a positive number"),
    # [[fmus]]
    ("fmus-a-table", add('[fmus]\nname = "f"'), "fmus", "a list"),
    ("fmus-missing-fmu", add('[[fmus]]\nname = "f"'), "fmus[0].fmu", "missing key"),
    ("fmus-name-plant", add('[[fmus]]\nname = "plant"\nfmu = "FirstOrderLag"'), "fmus[0].name", "other than plant"),
    ("fmus-missing-file", add('[[fmus]]\nname = "f"\nfmu = "nope.fmu"'), "fmus[0].fmu", "an existing .fmu file"),
    ("fmus-no-binary", lambda d, lag: _without_binary(d, lag, add('[[fmus]]\nname = "f"\nfmu = "{f}"')),
     "fmus[0].fmu", "cannot load its binary"),
    ("fmus-unknown-input", lambda d, lag: add(f'[[fmus]]\nname = "f"\nfmu = "{lag}"\ninputs = {{ nope = "x_meas" }}'),
     "fmus[0].inputs.nope", "a Real input"),
    ("fmus-output-not-an-input", lambda d, lag: add(f'[[fmus]]\nname = "f"\nfmu = "{lag}"\ninputs = {{ y = "x_meas" }}'),
     "fmus[0].inputs.y", "a Real input"),
    ("fmus-signal-twice", lambda d, lag: add(f'[[fmus]]\nname = "f"\nfmu = "{lag}"\noutputs = {{ y = "x_meas" }}'),
     "fmus[0]", "produced twice"),
    ("fmus-parameter-range", lambda d, lag: add(f'[[fmus]]\nname = "f"\nfmu = "{lag}"\n'
                                                f'parameters = {{ "lag.T" = -1.0 }}'), "fmus[0].parameters.lag.T",
     "the range"),
    # [wiring]
    ("wiring-unknown-block", add('[wiring]\n"pump.x" = "y"'), "wiring.pump.x", "block one of reference"),
    ("wiring-no-port", add('[wiring]\n"reader" = "y"'), "wiring.reader", "block.port"),
    ("wiring-unknown-port", add('[wiring]\n"reader.voltage" = "y"'), "wiring.reader.voltage", "has no port"),
    ("wiring-absent-block", add('[wiring]\n"stiffness_reference.S_d" = "y"'), "wiring.stiffness_reference.S_d",
     "no stiffness_reference block"),
    ("wiring-no-estimator", add('[wiring]\n"estimator.S_b_est" = "y"'), "wiring.estimator.S_b_est", "no estimator"),
    ("wiring-signal-nobody-produces", add('[wiring]\n"reader.V_sensor" = "nothing"'), "wiring", "nothing produces"),
    ("wiring-block-loop", add('[wiring]\n"reader.V_sensor" = "x_meas"'), "wiring", "loop"),
    ("wiring-signal-not-a-string", add('[wiring]\n"reader.V_sensor" = 1'), "wiring.reader.V_sensor", "a string"),
    # record
    ("record-a-string", top('record = "x"'), "record", "a list"),
    ("record-unknown", top('record = ["bend.nope"]'), "record[0]", "expected a variable of SoftRobot.fmu"),
    ("record-an-input", top('record = ["V_sma2"]'), "record[0]", "input"),
    ("record-twice", top('record = ["T2", "T2"]'), "record[1]", "each variable once"),
    ("record-number", top("record = [1]"), "record[0]", "a string"),
    ("integer-of-5001-digits", edit("duration = 20.0", "duration = 1" + "0" * 5000), None, "at most 300 digits"),
]

# A 401-digit TOML integer in every numeric key (math.isfinite raises OverflowError on it): one line naming the key.
BIG = "1" + "0" * 400
BIG_KEYS = [
    ("duration", edit("duration = 20.0", f"duration = {BIG}"), "duration"),
    ("dt", edit("dt = 0.05", f"dt = {BIG}"), "dt"),
    ("dt-negative", edit("dt = 0.05", f"dt = -{BIG}"), "dt"),
    ("seed", top(f"seed = {BIG}"), "seed"),
    ("reference-value", ref(f'kind = "step"\nvalue = {BIG}'), "reference.value"),
    ("reference-at", ref(f'kind = "step"\nat = {BIG}'), "reference.at"),
    ("reference-initial", ref(f'kind = "step"\ninitial = {BIG}'), "reference.initial"),
    ("reference-start", ref(f'kind = "expr"\nexpr = "20"\nstart = {BIG}'), "reference.start"),
    ("square-level", ref(f'kind = "square"\nsegments = [[1, 2, {BIG}]]'), "reference.segments[0][2]"),
    ("sine-frequency", ref(f'kind = "sine"\nsegments = [[1, 2, 30, 1, {BIG}]]'), "reference.segments[0][4]"),
    ("metric-window", edit("window = [5, 20]", f"window = [5, {BIG}]"), "metrics[0].window[1]"),
    ("metric-paper", edit("window = [5, 20]", f"window = [5, 20]\npaper = {{ tde = {BIG} }}"), "metrics[0].paper.tde"),
    ("metric-tolerance", edit("window = [5, 20]", f"window = [5, 20]\ntolerance = {BIG}"), "metrics[0].tolerance"),
    ("plant-parameter", add(f'[plant]\nparameters = {{ "flex.adc_bits" = {BIG} }}'), "plant.parameters.flex.adc_bits"),
    ("controller-parameter", add(f"[controller.tde]\nB = {BIG}"), "controller.tde.B"),
    ("controller-parameter-negative", add(f"[controller.tde]\nB = -{BIG}"), "controller.tde.B"),
    ("reader-parameter", add(f"[controller.reader]\nV_max = {BIG}"), "controller.reader.V_max"),
    ("controller-vector", ef(f"[controller.estimated_force]\nD_e = [{BIG}, 1, 1, 1, 1, 1, 1, 1, 1]"),
     "controller.estimated_force.D_e"),
    ("estimator-variable", ef(f'[controller.estimator]\n"stiffness_heat.drive" = {BIG}'),
     "controller.estimator.stiffness_heat.drive"),
    ("estimator-mismatch", ef(f"[controller.estimator]\nmismatch = {BIG}"), "controller.estimator.mismatch"),
    ("stiffness-initial", add(f'[stiffness]\nkind = "closed_loop"\ninitial = {BIG}\nsegments = [[1, 5, "700"]]'),
     "stiffness.initial"),
    ("stiffness-pulse", add(f'[stiffness]\nkind = "open_loop"\npulses = [[1, 2, {BIG}]]'), "stiffness.pulses[0][2]"),
    ("stiffness-segment-start", add(f'[stiffness]\nkind = "closed_loop"\nsegments = [[{BIG}, 5, "700"]]'),
     "stiffness.segments[0][0]"),
    ("self-sensing-parameter", add(f'[stiffness]\nkind = "closed_loop"\nsegments = [[1, 5, "700"]]\n'
                                   f'[controller.self_sensing]\ntau = {BIG}'), "controller.self_sensing.tau"),
    ("fmus-parameter", add(f'[[fmus]]\nname = "f"\nfmu = "FirstOrderLag"\nparameters = {{ "lag.T" = {BIG} }}'),
     "fmus[0].parameters.lag.T"),
]
CASES += [(f"integer-401-digits-{k}", text, key, "401 digits") for k, text, key in BIG_KEYS]


def _mkdir(p):
    p.mkdir()
    return p


def _fifo(p):
    os.mkfifo(p)
    return p


def _link(p, target):
    p.symlink_to(target)
    return p


def _with_dir(d, text):
    (d / "dir.fmu").mkdir()
    p = d / "s.toml"
    p.write_text(text.replace("{d}", str(d)))
    return p


def _with_file(d, name, data, text):
    (d / name).write_bytes(data)
    p = d / "s.toml"
    p.write_text(text.replace("{f}", str(d / name)))
    return p


def _with_zip(d, text):
    with zipfile.ZipFile(d / "junk.fmu", "w") as z:
        z.writestr("readme.txt", "not an FMU")
    p = d / "s.toml"
    p.write_text(text.replace("{f}", str(d / "junk.fmu")))
    return p


def _with_entries(d, n, text):
    with zipfile.ZipFile(d / "many.fmu", "w") as z:
        z.writestr("modelDescription.xml", "<fmiModelDescription/>")
        for k in range(n):
            z.writestr(f"resources/{k}", b"")
    p = d / "s.toml"
    p.write_text(text.replace("{f}", str(d / "many.fmu")))
    return p


def _without_binary(d, fmu, text):
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(d / "nobin.fmu", "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item.filename))
    return text.replace("{f}", str(d / "nobin.fmu"))


def test_the_corpus_has_every_kind_once():
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids)) and len(ids) >= 71


@pytest.mark.parametrize("case, content, key, fragment", CASES, ids=[c[0] for c in CASES])
def test_malformed_scenario_is_one_line(case, content, key, fragment, tmp_path, capsys, fmu_path):
    if callable(content):
        content = content(tmp_path, fmu_path("FirstOrderLag")) if content.__code__.co_argcount == 2 \
            else content(tmp_path)
    if isinstance(content, (str, bytes)):
        path = tmp_path / "s.toml"
        (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)
    else:
        path = content
    out = tmp_path / "out"
    code = main(["run", str(path), "-o", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1, err
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"smarobot: error: {path}: "), err
    if key is not None:
        assert f"{path}: {key}: " in err, err
    assert fragment in err, err
    assert not out.exists()                    # checked before anything ran


@pytest.mark.parametrize("args, fragment", [
    (["run"], "give scenario files or --all"),
    (["run", "--all", "x.toml"], "give scenario files or --all"),
    (["simulate", "x.fmu", "--step", "0"], "argument --step: expected a positive number"),
    (["simulate", "x.fmu", "--stop-time", "inf"], "argument --stop-time: expected a finite number"),
    (["simulate", "x.fmu", "--start", "a=nan"], "--start 'a=nan': expected NAME=NUMBER"),
    (["analyse", "--dt", "nan"], "argument --dt: expected a finite number"),
    (["analyse", "--x", "big"], "argument --x: expected a number"),
    (["frobnicate"], "invalid choice"),
])
def test_usage_errors_are_one_line_with_status_2(args, fragment, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and fragment in err, err


# Every number of a scenario that uses every table, replaced by each hostile value: the run either is valid
# or ends with status 1 and one line; never a traceback (31 positions x 12 values).
FULL = '''title = "t"
duration = 20.0
dt = 0.05
seed = 1
controllers = ["estimated_force"]
[plant]
parameters = { "flex.adc_bits" = 12 }
[reference]
kind = "sine"
segments = [[1, 10, 30, 5, 0.1]]
initial = 30.0
[stiffness]
kind = "open_loop"
pulses = [[2, 4, 1.0]]
[controller.estimated_force]
V_max = 6.0
D_e = [-5.0, -2.5, -1.0, -0.5, 0.0, 0.5, 1.0, 2.5, 5.0]
[controller.reader]
V_min = 2.66
[controller.estimator]
mismatch = 1.0
[[metrics]]
kind = "max_min_error"
window = [5, 20]
paper = { estimated_force = [1.0, -1.0] }
tolerance = 1.0
[[fmus]]
name = "f"
fmu = "FirstOrderLag"
parameters = { "lag.T" = 1.0 }
'''
HOSTILE_VALUES = [BIG, "-" + BIG, "1e400", "nan", "true", '"x"', "[]", "{}", "1979-05-27", f"[{BIG}]",
                  pytest.param("-0.0", marks=pytest.mark.slow), pytest.param("1e-400", marks=pytest.mark.slow)]  # they run


@pytest.mark.parametrize("value", HOSTILE_VALUES, ids=["big", "-big", "1e400", "nan", "bool", "string", "list", "table",
                                                       "date", "list-of-big", "-0.0", "1e-400"])
def test_every_number_replaced_by_a_hostile_value_is_one_line_or_runs(value, tmp_path, capsys):
    import re

    positions = [(m.start(), m.end()) for m in re.finditer(r"(?<![\w.\"])-?\d+(\.\d+)?(?![\w.\"])", FULL)]
    assert len(positions) == 31
    path, out = tmp_path / "s.toml", tmp_path / "out"
    for a, b in positions:
        path.write_text(FULL[:a] + value + FULL[b:])
        try:
            code = main(["run", str(path), "-o", str(out), "--quiet"])
        except BaseException as e:                       # noqa: BLE001 - the point of the test
            pytest.fail(f"{FULL[max(0, a - 30):a]!r} <- {value[:12]}: raised {type(e).__name__}: {e}")
        err = capsys.readouterr().err
        assert code in (0, 1) and len(err.splitlines()) <= 1 and (code == 0) == (err == ""), \
            (FULL[max(0, a - 30):a], value[:12], code, err)
        if code == 1:
            assert err.startswith(f"smarobot: error: {path}: "), err
