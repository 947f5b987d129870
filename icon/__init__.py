"""ICON: Implicit Clothed humans Obtained from Normals, as a staged workflow.

The library is organised by what each part does:

- :mod:`icon.body`    parametric bodies (anny by default) behind one interface
- :mod:`icon.render`  cameras, the ray-cast renderer and the differentiable renderer
- :mod:`icon.stages`  the pure functions that the workflow's rules call
- :mod:`icon.io`      atomic file writing and image helpers
- :mod:`icon.bench`   benchmarks that print machine-readable figures

Importing :mod:`icon` has no side effects.
"""

__version__ = "0.1.0"
