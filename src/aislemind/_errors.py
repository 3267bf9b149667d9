"""The exception tree of aislemind.

Every error caused by bad input derives from :class:`AislemindError` and from the
built-in exception a caller would naturally catch (mostly :class:`ValueError`).
The command line prints such errors as one line and exits with status 2; any
other exception is a bug and keeps its traceback.

=====================  ==========================================================
exception              raised when
=====================  ==========================================================
``MapError``           a floorplan (ROS map or vector layout) is missing, unreadable
                       or inconsistent
``GoalError``          a goal cannot be placed on the floorplan or the goal set is
                       invalid (duplicate id, too many goals, ...)
``InputError``         a pose, robot, parameter or scenario file is unreadable or
                       lacks a required field
``ParameterError``     a model parameter is outside its valid range
``NumericalError``     a computation cannot give a trustworthy number (a belief
                       that underflowed, an iteration that did not converge)
=====================  ==========================================================
"""

from __future__ import annotations

__all__ = ["AislemindError", "GoalError", "InputError", "MapError", "NumericalError", "ParameterError"]


class AislemindError(Exception):
    """Base class of all errors caused by bad input to aislemind."""


class MapError(AislemindError, ValueError):
    """A floorplan is missing, unreadable or inconsistent."""


class GoalError(AislemindError, ValueError):
    """A goal cannot be placed, or the set of goals is invalid."""


class InputError(AislemindError, ValueError):
    """An input file (poses, robots, parameters, scenario) is unreadable or incomplete."""


class ParameterError(AislemindError, ValueError):
    """A model parameter is outside its valid range."""


class NumericalError(AislemindError, FloatingPointError):
    """A computation cannot give a trustworthy number: a belief that underflowed to zero,
    an iteration that did not converge. Usually a parameter far out of its range."""
