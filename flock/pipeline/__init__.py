"""flock's pipeline stages as library functions: each reads datasets and configs and writes files.

:mod:`flock.pipeline.generate` rolls out a behaviour policy and writes MCAP datasets
(``flock generate``); the command line in :mod:`flock.cli` only parses and calls them.
"""
