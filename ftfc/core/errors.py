"""Exceptions of ftfc.

Every error a user can cause (a bad scenario, an impossible design, an untrimmable flight
condition) is an :class:`FtfcError`. Its message is one line that says what was asked, what went
wrong and what to change; the command line prints it and exits with status 2, no traceback.
"""

from __future__ import annotations

__all__ = [
    "FtfcError",
    "ModelError",
    "DesignError",
    "ScenarioError",
    "TrimError",
    "LinearisationError",
    "AircraftError",
    "SimulationError",
    "CampaignError",
    "ReportError",
    "OutputError",
]


class FtfcError(Exception):
    """Base class of every error ftfc raises on purpose."""


class ModelError(FtfcError, ValueError):
    """A linear model is malformed (shapes, names, units do not agree)."""


class DesignError(FtfcError):
    """An observer or controller cannot be designed; the message names the failed condition."""


class ScenarioError(FtfcError, ValueError):
    """A scenario or campaign file is invalid; the message names the file and the key."""


class TrimError(FtfcError):
    """A flight condition could not be trimmed; the message names condition, Mach and JSBSim's words."""


class LinearisationError(FtfcError):
    """A linear model could not be obtained about a trim point."""


class AircraftError(FtfcError):
    """The JSBSim aircraft could not be composed or loaded."""


class SimulationError(FtfcError):
    """A simulation could not be set up (a run that diverges is a result, not an error)."""


class CampaignError(FtfcError):
    """A campaign could not be run or resumed."""


class ReportError(FtfcError):
    """A report could not be built from stored results."""


class OutputError(FtfcError):
    """An output path cannot be written (a file where a folder is asked, not writable, a
    kernel file system, a folder holding results it must not replace); checked before flying."""
