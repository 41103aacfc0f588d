"""Exceptions raised by the core; nodes catch them, log, report and keep running."""


class GerotorError(Exception):
    """Base class of every error the core raises on purpose."""


class ParameterError(GerotorError, ValueError):
    """A parameter value is of the wrong type, out of range or inconsistent."""


class SignalError(GerotorError, ValueError):
    """Input samples cannot be processed (NaN, wrong rate, too short, ...)."""


class DiagnosisError(GerotorError):
    """The recording cannot be diagnosed; the message says what is missing."""
