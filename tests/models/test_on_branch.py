"""on_branch (models/functions.py): the branch memory's value selects one of two expressions, the
blend branch A + (1 - branch) B at 0 and 1, with only the one taken evaluated in C."""

import subprocess

import sympy as sp

from smarobot.cosim.blocks import native
from smarobot.fmu.cprint import CPrinter
from smarobot.fmu.runtime import FOLDER
from smarobot.models.block import Block, Param, Port
from smarobot.models.functions import on_branch, python_namespace

b, a, c = sp.symbols("b a c", real=True)


def test_numbers_select_and_the_python_twin_agrees():
    assert on_branch(1, a, c) == a and on_branch(0, a, c) == c
    f = sp.lambdify((b, a, c), on_branch(b, a, c), modules=[python_namespace(), "math"])
    assert f(1.0, 2.5, -1.0) == 2.5 and f(0.0, 2.5, -1.0) == -1.0


def test_its_derivative_is_the_branch_taken():
    e = on_branch(b, a**2, sp.sin(c))
    assert e.diff(a).subs(b, 1) == 2 * a and e.diff(a).subs(b, 0) == 0
    assert e.diff(c).subs(b, 0) == sp.cos(c) and e.diff(c).subs(b, 1) == 0
    assert e.diff(b) == 0                                   # a memory: constant between events


def test_c_evaluates_only_the_branch_taken(tmp_path):
    """The C twin is a macro: the branch not taken is not evaluated (here it would count a call)."""
    expr = CPrinter({b: "branch"}).doprint(on_branch(b, sp.Symbol("taken"), sp.Symbol("other")))
    src = tmp_path / "t.c"
    src.write_text(f'''#include <stdio.h>
#define M_PI 3.14159265358979323846          /* model.h's, in an FMU (strict C99 has none) */
#include "smarobot_functions.h"
static int calls = 0;
static double count(double v) {{ calls++; return v; }}
#define taken count(1.0)
#define other count(2.0)
int main(void) {{
    double branch = 1.0, y1 = {expr};
    branch = 0.0;
    double y0 = {expr};
    printf("%g %g %d\\n", y1, y0, calls);
    return 0;
}}
''')
    exe = tmp_path / "t"
    subprocess.run(["cc", "-std=c99", "-Wall", "-I", str(FOLDER), "-o", str(exe), str(src), "-lm"], check=True)
    assert subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split() == ["1", "2", "2"]


class Pick(Block):
    """y = taken on branch 1, else 1/z."""
    params = {"branch": Param(1.0, "1", "the branch")}
    inputs = {"taken": Port("1", "the heating side"), "z": Port("1", "the cooling side's divisor")}
    outputs = {"y": Port("1", "the branch's value")}

    def output(self, t, x, u, p):
        return {"y": on_branch(p.branch, u.taken, 1 / u.z)}


def test_a_python_block_evaluates_only_the_branch_taken():
    """A block on the master runs as Python printed from its equations (cosim/blocks.py)."""
    assert native(Pick()).step(0.0, {"taken": 2.0, "z": 0.0})["y"] == 2.0      # 1/z not evaluated
    assert native(Pick(), branch=0.0).step(0.0, {"taken": 2.0, "z": 4.0})["y"] == 0.25
