"""The study: protocols, plans, the participant store, sessions, the terminal, recording and export."""
