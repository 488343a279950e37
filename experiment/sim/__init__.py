"""Simulated studies: the closed-loop table, virtual cohorts, the paper's tuning loop, power by simulation."""
