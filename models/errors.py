"""The one base class of every error smarobot reports to a user.

Each package raises its own subclass (ModelError, BuildError, FmuError, ScenarioError, ...);
the command line catches SmarobotError and nothing broader, so a real bug keeps its traceback.
This module imports nothing, so the CLI can catch errors without loading SymPy.
"""


class SmarobotError(Exception):
    """An error in user input or in a run that the message explains in one line."""


class ModelError(SmarobotError):
    """An error in a block or diagram declaration; the message names the culprit."""
