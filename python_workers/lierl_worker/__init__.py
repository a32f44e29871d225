"""lierl's training worker: a resolved job file in, metrics and a completion marker out.

Importing the package registers the study's environments with gymnasium.
"""

from lierl_worker.envs import register as _register

__version__ = "0.1.0"

_register()
