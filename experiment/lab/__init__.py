"""The lab's real-time processes: the clock and runner, real-time scheduling, the loop node, simulated
participants and device bridges. Nothing here reads or writes the participant store."""
