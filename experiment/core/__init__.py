"""The pure core: scene, models, algorithms, the loop step, metrics and simulated people.

Values in, values out: no clock, bus, files or screen, so replay is exact and tests are fast.
"""
