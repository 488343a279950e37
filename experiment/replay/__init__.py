"""Replay: recorded trials fed back through the loop (regression and counterfactual), and a trial's timeline."""
