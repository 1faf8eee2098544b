"""The errors segway-gym raises for what a user can fix: one base, one line of message each.

Every layer raises these (and plain ``ValueError``/``TypeError`` for a bad
argument of a function), and the command lines print them as one line,
``<command>: error: <message>``, instead of a traceback. Each is also the
built-in error of its kind: a bad file, setting, policy or export is a
``ValueError``, so code that catches a bad value catches them too; a run that
the machine stopped (a full disk) is an ``OSError``.

>>> issubclass(ConfigError, SegwayGymError) and issubclass(ConfigError, ValueError)
True
>>> issubclass(RunError, OSError) and not issubclass(RunError, ValueError)
True
"""

from __future__ import annotations


class SegwayGymError(Exception):
    """What a user can fix (a bad file, setting or policy, a full disk); the message is one line that says which."""


class ConfigError(SegwayGymError, ValueError):
    """A bad hyperparameter file, setting, run folder or study."""


class PolicyError(SegwayGymError, ValueError):
    """A policy argument that names nothing loadable, or a model that does not fit the task."""


class ExportError(SegwayGymError, ValueError):
    """A model that cannot be exported, or a policy file that cannot be loaded as an exported policy."""


class RunError(SegwayGymError, OSError):
    """A training run that cannot go on for a reason outside it (a full disk); ``--resume`` continues it after."""


__all__ = ["SegwayGymError", "ConfigError", "PolicyError", "ExportError", "RunError"]
