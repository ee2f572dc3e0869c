"""Evaluations of the pipeline's stages on labeled data (``fallguard eval NAME``).

Each evaluation is a module of this package exposing ``add_arguments(parser)`` and
``run(args) -> int``; ``fallguard.cli.eval`` lists them in ``EVALUATIONS``.
"""
