"""The one base class of every error smarobot reports to a user.

Each package raises its own subclass (ModelError, BuildError, FmuError, ScenarioError, ...);
the command line catches SmarobotError and nothing broader, so a real bug keeps its traceback.
This module imports nothing of smarobot or SymPy (math only), so the CLI can catch errors without
loading SymPy.
"""

import math


class SmarobotError(Exception):
    """An error in user input or in a run that the message explains in one line."""


class ModelError(SmarobotError):
    """An error in a block or diagram declaration; the message names the culprit."""


def describe(error: BaseException, limit: int = 300) -> str:
    """'TypeName: message' of any exception (one line, at most `limit` characters), also for one
    whose __str__ itself raises: what a message shows of an error raised by a user's code."""
    if isinstance(error, SystemExit):          # sys.exit() in a user's code: not a way to end a run
        try:
            shown = repr(error.code) if isinstance(error.code, (int, str, type(None))) else "..."
        except BaseException:                   # noqa: BLE001 - an integer too long to print
            shown = "..."
        shown = shown if len(shown) <= 40 else shown[:37] + "..."
        return f"SystemExit (sys.exit({shown}), which smarobot does not let end the program)"
    try:
        name = type(error).__name__
    except BaseException:                       # noqa: BLE001 - a hostile exception class
        name = "exception"
    try:
        text = str(error)
    except BaseException:                       # noqa: BLE001
        text = "(its message cannot be shown)"
    if not isinstance(text, str):
        text = ""
    text = " ".join("".join(c if c.isprintable() else " " for c in text[:4 * limit]).split())
    out = f"{name}: {text}" if text else name
    return out if len(out) <= limit else out[:limit - 3] + "..."


MAX_INT_DIGITS = 300      # an integer given where a number is expected: within float range (1.8e308)
_INT_LIMIT = 10 ** MAX_INT_DIGITS


def finite(value) -> bool:
    """A finite real number, without raising: an int within float range (|n| < 1e300; TOML and
    Python integers are unbounded and math.isfinite(10**400) raises OverflowError), or a float
    (or other real) that is finite. bool, str, complex, None: False."""
    if isinstance(value, bool):
        return False
    if isinstance(value, int):
        return -_INT_LIMIT < value < _INT_LIMIT
    try:
        return math.isfinite(value) and not isinstance(value, complex)
    except (TypeError, ValueError, OverflowError):
        return False


def shown(value, limit: int = 60) -> str:
    """repr(value) for a message: one line, at most `limit` characters, an integer too long to print as
    its number of digits, never raising."""
    if isinstance(value, int) and not isinstance(value, bool) and not finite(value):
        try:
            return f"an integer of {len(str(abs(value)))} digits"
        except ValueError:
            return "an integer of more than 4300 digits"
    try:
        text = " ".join(repr(value).split())
    except Exception:                          # noqa: BLE001 - a repr that raises, a nested huge integer
        text = f"a {type(value).__name__}"
    return text if len(text) <= limit else text[:limit - 3] + "..."
