"""alpromp: active learning of Probabilistic Movement Primitives.

Reference implementation of Conkey & Hermans, "Active Learning of Probabilistic Movement
Primitives", Humanoids 2019. See ``docs/architecture.md`` for the module map and conventions.
"""

__version__ = "0.1.0"
