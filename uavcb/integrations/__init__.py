"""Bridges to outside MARL frameworks (optional dependencies, imported on demand).

* :mod:`uavcb.integrations.benchmarl`: the UVAA game as a BenchMARL task
  (``pip install -e '.[benchmarl]'``).
"""
