"""Diagram: block instances wired by name, compiled to one FlatModel.

    class Heater(Diagram):
        '''A lag driven through a gain.'''
        gain = Gain(k=2.0)
        lag = FirstOrderLag(T=0.5)
        connections = [("gain.y", "lag.u")]
        inputs = {"u": "gain.u"}             # top-level input -> block input(s)
        outputs = {"y": "lag.y"}             # top-level output <- block output

Block instances are the class attributes (or the `blocks` argument); a connection goes
from "block.output" to "block.input". Compiling checks that every block input is
driven exactly once, that connected units agree, and that no chain of direct
feedthroughs closes on itself; each error names the culprit. Every name and text
follows the rules of models/block.py (docs/blocks.md, "Names"), checked here, before
anything is generated from them. A SampledBlock (models/sampled.py) becomes a Clock
of the flat model with a counter memory.
"""

from __future__ import annotations

import warnings

import sympy as sp
from sympy.core.relational import Relational
from sympy.logic.boolalg import BooleanAtom, BooleanFunction

from .block import (RESERVED_NAMES, TIME, Block, ModelError, Namespace, When, check_experiment, check_model_name,
                    check_name, check_text, shown_name, symbol)
from .equations import NotAnExpression, as_expression, problem, replace_literally
from .errors import describe
from .flat import Clock, Event, FlatModel, Variable
from .sampled import COUNTER, OFFSET, PERIOD, SampledBlock
from .units import parse_unit


class Diagram:
    """Base class of plant diagrams; see the module docstring."""

    connections: list = []
    inputs: dict = {}
    outputs: dict = {}
    experiment: dict = {}
    description: str = ""

    def __init__(self, name: str | None = None, blocks: dict | None = None, connections=None,
                 inputs=None, outputs=None, experiment=None, description=None):
        self.name = name or type(self).__name__
        found = {}
        for klass in reversed(type(self).__mro__):
            found.update({k: v for k, v in vars(klass).items() if isinstance(v, Block)})
        found.update(blocks or {})
        self.blocks = found
        self.connections = list(type(self).connections if connections is None else connections)
        self.inputs = dict(type(self).inputs if inputs is None else inputs)
        self.outputs = dict(type(self).outputs if outputs is None else outputs)
        self.experiment = dict(type(self).experiment if experiment is None else experiment)
        doc = type(self).__doc__ if type(self) is not Diagram else ""
        self.description = description if description is not None else (self.description or _first_line(doc))

    # True: a block input is substituted into the block's equations as is, without SymPy's
    # re-simplification (the whole-loop diagram's: folding a Piecewise that lands in a Piecewise
    # condition costs tens of seconds for an expression that means the same)
    literal_substitution: bool = False

    def compile(self) -> FlatModel:
        return _Compiler(self).run()


def block_equations(blk: Block, node: str = "block", diagram: str = "Block") -> dict:
    """One block's own equations in its own symbols, checked as Diagram.compile checks them (no
    flattening): {"p", "x", "u": name -> symbol, "deriv", "out", "sample", "events", ...}. What
    the master's Python blocks and the analysis of a sampled block compile from."""
    return _Compiler(Diagram(name=diagram, blocks={node: blk}))._block_equations(node, blk)


def _first_line(doc: str | None) -> str:
    return (doc or "").strip().splitlines()[0].strip() if (doc or "").strip() else ""


class _Compiler:
    def __init__(self, diagram: Diagram):
        self.d = diagram
        name = diagram.name
        self.where = f"diagram {shown_name(name) if isinstance(name, str) else repr(name)}"

    def fail(self, msg: str):
        raise ModelError(f"{self.where}: {msg}")

    def _check_header(self):
        """The diagram's own name, description and default experiment."""
        check_model_name(self.d.name, "diagram name")
        check_text(self.d.description, f"{self.where}: description")
        check_experiment(self.d.experiment, self.where)

    # -- step 1: each block's own equations, in its own symbols --------------------
    def run(self) -> FlatModel:
        self._check_header()
        if not self.d.blocks:
            self.fail("has no blocks")
        self.raw = {b: self._block_equations(b, blk) for b, blk in self.d.blocks.items()}
        self.drivers = {}      # "b.in" -> ("conn", "a.out") | ("input", top name)
        self._connect()
        self._top_inputs()
        self._check_all_driven()
        self._check_loops()
        self.resolved = {}
        return self._flatten()

    def _block_equations(self, bname: str, blk: Block) -> dict:
        try:
            check_name(bname, "block name")
        except ModelError as e:
            self.fail(str(e))
        kind = type(blk).__name__
        own = f"block {bname!r} ({kind})"
        try:
            blk.check_declaration()
        except ModelError as e:
            self.fail(f"{own}: {e}")
        p = {k: symbol(f"{bname}.{k}") for k in blk.params}
        x = {k: symbol(f"{bname}.{k}") for k in list(blk.states) + list(blk.memories)}
        u = {k: symbol(f"{bname}.{k}") for k in blk.inputs}
        ns = (TIME, Namespace(own, "state", x), Namespace(own, "input", u), Namespace(own, "parameter", p))
        allowed = {TIME, *p.values(), *x.values(), *u.values()}
        try:
            with warnings.catch_warnings():     # a warning the block's code prints is not a line of ours
                warnings.simplefilter("ignore")
                deriv = blk.deriv(*ns) or {}
                out = blk.output(*ns) or {}
                events = blk.events(*ns) or []
        except (ModelError, KeyboardInterrupt):
            raise
        except BaseException as e:  # noqa: BLE001 - a bug in the block's equations (SystemExit too): say which block
            raise ModelError(f"{self.where}: {own}: equations raised {describe(e)}") from None
        deriv = self._exprs(own, "deriv()", deriv, set(blk.states), allowed)
        out = self._exprs(own, "output()", out, set(blk.outputs), allowed)
        whens, names = [], set()
        for k, w in enumerate(events):
            if not isinstance(w, When):
                self.fail(f"{own}: events() must return When records, got {w!r}")
            if w.direction not in (-1, 0, 1):
                self.fail(f"{own}: event direction must be +1, -1 or 0, got {w.direction!r}")
            name = w.name or f"event{k}"
            try:
                check_name(name, f"{own}: event name")
            except ModelError as e:
                self.fail(str(e))
            if name in names:
                self.fail(f"{own}: two events are named {name!r}; give each its own name")
            names.add(name)
            ind = self._exprs(own, f"event {name!r} indicator", {"z": w.indicator}, {"z"}, allowed)["z"]
            targets = set(blk.states) | set(blk.memories)
            bad = set(w.update) - targets
            if bad:
                self.fail(f"{own}: event {name!r} updates {sorted(bad)}, which are not states or memories "
                          f"of the block ({', '.join(sorted(targets)) or 'none'})")
            upd = self._exprs(own, f"event {name!r} update", dict(w.update), set(w.update), allowed)
            whens.append((name, ind, w.direction, upd))
        sample = self._sample_update(own, bname, blk, ns, allowed) if isinstance(blk, SampledBlock) else None
        return {"block": blk, "p": p, "x": x, "u": u, "deriv": deriv, "out": out, "events": whens,
                "sample": sample}

    def _sample_update(self, own, bname, blk, ns, allowed) -> dict:
        """A sampled block's update(k, x, u, p), checked like an event update."""
        k = symbol(f"{bname}.{COUNTER}")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                upd = blk.update(k, *ns[1:])
        except (ModelError, KeyboardInterrupt):
            raise
        except BaseException as e:  # noqa: BLE001 - user code, SystemExit too
            raise ModelError(f"{self.where}: {own}: update() raised {describe(e)}") from None
        upd = {} if upd is None else upd
        if not isinstance(upd, dict):
            self.fail(f"{own}: update() must return a dict, got {type(upd).__name__}")
        targets = set(blk.states) | set(blk.memories)
        bad = set(upd) - targets
        if bad:
            self.fail(f"{own}: update() sets {', '.join(sorted(bad))}, which are not memories or states "
                      f"of the block ({', '.join(sorted(targets)) or 'none'})")
        return self._exprs(own, "update()", upd, set(upd), allowed | {k})

    def _exprs(self, own, what, given, expected, allowed) -> dict:
        if not isinstance(given, dict):
            self.fail(f"{own}: {what} must return a dict, got {type(given).__name__}")
        missing, extra = expected - set(given), set(given) - expected
        if missing:
            self.fail(f"{own}: {what} gives no equation for {', '.join(sorted(missing))}")
        if extra:
            self.fail(f"{own}: {what} returns unknown names {', '.join(sorted(extra))}")
        result = {}
        for k, e in given.items():
            try:
                e = as_expression(e)            # never sympify: a string would be evaluated
            except NotAnExpression as err:
                self.fail(f"{own}: {what}[{k!r}] {err}")
            if isinstance(e, (Relational, BooleanFunction, BooleanAtom)):
                self.fail(f"{own}: {what}[{k!r}] is a condition ({' '.join(str(e).split())[:60]}); give a real-valued "
                          f"expression")
            why = problem(e)
            if why:
                self.fail(f"{own}: {what}[{k!r}] {why}")
            foreign = e.free_symbols - allowed
            if foreign:
                self.fail(f"{own}: {what}[{k!r}] uses symbols that are not the block's own: "
                          f"{', '.join(sorted(map(str, foreign)))}")
            result[k] = e
        return result

    # -- step 2: wiring ---------------------------------------------------------------
    def _port(self, ref, ctx):
        if not isinstance(ref, str) or ref.count(".") != 1:
            self.fail(f"{ctx}: {ref!r} is not of the form 'block.port'")
        bname, port = ref.split(".")
        if bname not in self.d.blocks:
            self.fail(f"{ctx}: no block {bname!r} (blocks: {', '.join(self.d.blocks)})")
        return bname, port, self.d.blocks[bname]

    def _output(self, ref, ctx):
        bname, port, blk = self._port(ref, ctx)
        if port not in blk.outputs:
            also = " (it is an input; connections go from an output to an input)" if port in blk.inputs else ""
            self.fail(f"{ctx}: block {bname!r} ({type(blk).__name__}) has no output {port!r}{also} "
                      f"(outputs: {', '.join(blk.outputs) or 'none'})")
        return blk.output_ports()[port]

    def _input(self, ref, ctx):
        bname, port, blk = self._port(ref, ctx)
        if port not in blk.inputs:
            also = " (it is an output; connections go from an output to an input)" if port in blk.outputs else ""
            self.fail(f"{ctx}: block {bname!r} ({type(blk).__name__}) has no input {port!r}{also} "
                      f"(inputs: {', '.join(blk.inputs) or 'none'})")
        return blk.input_ports()[port]

    def _drive(self, dst, how, ctx):
        if dst in self.drivers:
            kind, src = self.drivers[dst]
            before = src if kind == "conn" else f"top-level input {src!r}"
            now = how[1] if how[0] == "conn" else f"top-level input {how[1]!r}"
            self.fail(f"{ctx}: input {dst!r} is driven twice: by {before} and by {now}")
        self.drivers[dst] = how

    def _connect(self):
        for c in self.d.connections:
            if not (isinstance(c, (tuple, list)) and len(c) == 2):
                self.fail(f"connection {c!r} must be a pair (source output, destination input)")
            src, dst = c
            ctx = f"connection ({src!r}, {dst!r})"
            sport, dport = self._output(src, ctx), self._input(dst, ctx)
            if not parse_unit(sport.unit).same_as(parse_unit(dport.unit)):
                self.fail(f"{ctx}: unit mismatch: {src} is in {sport.unit!r} but {dst} expects {dport.unit!r}")
            self._drive(dst, ("conn", src), ctx)

    def _top_inputs(self):
        self.top_inputs = {}
        for name, targets in self.d.inputs.items():
            self._check_top_name(name, "top-level input")
            ctx = f"top-level input {name!r}"
            targets = [targets] if isinstance(targets, str) else list(targets)
            if not targets:
                self.fail(f"{ctx}: drives no block input")
            ports = [self._input(t, ctx) for t in targets]
            for t, port in zip(targets[1:], ports[1:]):
                if not parse_unit(port.unit).same_as(parse_unit(ports[0].unit)):
                    self.fail(f"{ctx}: unit mismatch: {targets[0]} is in {ports[0].unit!r} but {t} in {port.unit!r}")
            for t in targets:
                self._drive(t, ("input", name), ctx)
            self.top_inputs[name] = ports[0]

    def _check_top_name(self, name, what):
        try:
            check_name(name, what)
        except ModelError as e:
            self.fail(str(e))
        if name in RESERVED_NAMES:
            self.fail(f"{what} {name!r}: the name is reserved (it is the time of every equation)")

    def _check_all_driven(self):
        missing = [f"{b}.{i}" for b, blk in self.d.blocks.items() for i in blk.inputs
                   if f"{b}.{i}" not in self.drivers]
        if missing:
            self.fail(f"input{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                      f"{'are' if len(missing) > 1 else 'is'} not connected; connect "
                      f"{'them' if len(missing) > 1 else 'it'} to a block output or list "
                      f"{'them' if len(missing) > 1 else 'it'} in the diagram's inputs")

    # -- step 3: algebraic loops --------------------------------------------------------
    def _feeds(self, out_ref):
        """Block outputs that `out_ref` depends on through direct feedthrough."""
        bname, port = out_ref.split(".")
        raw = self.raw[bname]
        used = raw["out"][port].free_symbols
        deps = []
        for i, sym in raw["u"].items():
            if sym in used:
                kind, src = self.drivers[f"{bname}.{i}"]
                if kind == "conn":
                    deps.append(src)
        return deps

    def _check_loops(self):
        color, stack = {}, []

        def visit(node):
            color[node] = 1
            stack.append(node)
            for nxt in self._feeds(node):
                if color.get(nxt) == 1:
                    cycle = stack[stack.index(nxt):] + [nxt]
                    blocks = []
                    for n in cycle[:-1]:
                        b = n.split(".")[0]
                        if b not in blocks:
                            blocks.append(b)
                    self.fail(f"algebraic loop through blocks {', '.join(blocks)}: "
                              f"{' <- '.join(cycle)} (each output depends directly on its input); "
                              f"break it with a state")
                if nxt not in color:
                    visit(nxt)
            stack.pop()
            color[node] = 2

        for b, blk in self.d.blocks.items():
            for o in blk.outputs:
                if f"{b}.{o}" not in color:
                    visit(f"{b}.{o}")

    # -- step 4: substitution -------------------------------------------------------------
    def _input_expr(self, ref):
        kind, src = self.drivers[ref]
        return symbol(src) if kind == "input" else self._output_expr(src)

    def _output_expr(self, ref):
        if ref not in self.resolved:
            bname, port = ref.split(".")
            self.resolved[ref] = self._substitute(bname, self.raw[bname]["out"][port])
        return self.resolved[ref]

    def _substitute(self, bname, expr):
        raw = self.raw[bname]
        subs = {sym: self._input_expr(f"{bname}.{i}") for i, sym in raw["u"].items() if sym in expr.free_symbols}
        if not subs:
            return expr
        return replace_literally(expr, subs) if self.d.literal_substitution else expr.xreplace(subs)

    def _flatten(self) -> FlatModel:
        m = FlatModel(name=self.d.name, description=self.d.description, experiment=dict(self.d.experiment))
        for name, port in self.top_inputs.items():
            m.inputs.append(Variable(name, "input", port.unit, port.description, port.start, port.min, port.max))
        exported = {}
        for name, ref in self.d.outputs.items():
            self._check_top_name(name, "top-level output")
            ctx = f"top-level output {name!r}"
            if name in self.top_inputs:
                self.fail(f"{ctx}: the name is already a top-level input")
            if not isinstance(ref, str):
                self.fail(f"{ctx}: expected 'block.output', got {ref!r}")
            port = self._output(ref, ctx)
            m.outputs.append(Variable(name, "output", port.unit, port.description, expr=self._output_expr(ref)))
            exported.setdefault(ref, name)
        for bname, raw in self.raw.items():
            blk = raw["block"]
            for k, decl in blk.params.items():
                m.params.append(Variable(f"{bname}.{k}", "parameter", decl.unit, decl.description,
                                         blk.param_value(k), decl.min, decl.max, tunable=decl.tunable))
            for k, decl in blk.states.items():
                m.states.append(Variable(f"{bname}.{k}", "state", decl.unit, decl.description,
                                         blk.start_value(k), decl.min, decl.max,
                                         expr=self._substitute(bname, raw["deriv"][k])))
            for k, decl in blk.memories.items():
                m.memories.append(Variable(f"{bname}.{k}", "memory", decl.unit, decl.description,
                                           blk.start_value(k)))
            for k, port in blk.output_ports().items():
                ref = f"{bname}.{k}"
                if k in raw["x"]:       # an output named after a state is that state: one name, one signal
                    if self._output_expr(ref) != raw["x"][k]:
                        self.fail(f"block {bname!r} ({type(blk).__name__}): output {k!r} has the name of a "
                                  f"state but another value; rename one of them")
                elif ref not in exported:
                    m.locals.append(Variable(ref, "local", port.unit, port.description, expr=self._output_expr(ref)))
            for name, ind, direction, upd in raw["events"]:
                m.events.append(Event(f"{bname}.{name}", self._substitute(bname, ind), direction,
                                      {f"{bname}.{k}": self._substitute(bname, e) for k, e in upd.items()}))
            if raw["sample"] is not None:
                m.clocks.append(self._clock(m, bname, raw))
        return m

    def _clock(self, m, bname, raw) -> Clock:
        """The clock of a sampled block and its counter memory (the number of samples taken)."""
        counter = f"{bname}.{COUNTER}"
        m.memories.append(Variable(counter, "memory", "1", "samples taken so far (the index of the next one)", 0.0))
        updates = {f"{bname}.{k}": self._substitute(bname, e) for k, e in raw["sample"].items()}
        updates[counter] = symbol(counter) + 1
        return Clock(bname, raw["p"][PERIOD], raw["p"].get(OFFSET, sp.S.Zero), counter, updates)
