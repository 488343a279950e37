"""The lab's real-time processes: the runtime (clock, runner, watchdog), the loop node, simulated
participants and device bridges. Nothing here reads or writes the participant store."""
