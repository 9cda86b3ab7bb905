"""The pipeline as library functions: identify → model.toml, design → design dir, compare → outputs, report.

Each step reads and writes its files through :mod:`cwstab.artifacts`, writes atomically (a staged
directory renamed in when complete) and raises only :class:`cwstab.errors.CwstabError`. The CLI,
``make``, the benchmarks and the tests call these; a CLI command only parses, calls one and prints.
"""
