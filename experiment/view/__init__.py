"""The browser views (viser, its only importer): the participant's projection and the
experimenter's monitor. They only observe the bus: never the store, never the color key."""
