"""Benchmarks run by ``fallguard bench NAME`` (and ``make bench`` = ``fallguard bench all``).

Each module here (not starting with ``_``) is one benchmark. It exposes

- ``DESCRIPTION``: one line for ``--help``;
- ``run(args) -> dict``: measures and returns a JSON-able report (see `_timing.report`);
- optionally ``add_arguments(parser)`` for its own options; ``all`` takes every module's
  options on one parser, so prefix their names (``--darknet-cfg``) and give defaults that
  suit ``all``.

Modules import heavy packages inside ``run`` so that ``fallguard --help`` stays fast.
"""
