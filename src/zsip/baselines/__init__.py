"""Methods compared in the benchmark, each a configuration of the same loop; a method is one file here.

Every module of this package is imported, and each registers its methods
with :func:`zsip.baselines.methods.register_method` (no list to edit).
"""

import importlib
import pkgutil

from zsip.baselines import methods

for _mod in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_mod.name}")

__all__ = ["methods"]
