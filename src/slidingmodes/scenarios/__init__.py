"""The built-in scenarios: one home folder each, found by scanning (never imported by name).

A home (``pzt_force_limit/`` for ``pzt-force-limit``) holds the experiment file
(``experiment.toml``; ``study.toml`` for a study) and its preset module ``preset.py`` (metrics,
channels, figures; the study runner for a study); :mod:`slidingmodes.experiment.homes` lists the
homes and loads a preset by its path. The plain modules here are what presets share.
"""
