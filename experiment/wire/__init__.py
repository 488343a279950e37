"""The wire: the versioned message schema (docs/WIRE.md) and the Zenoh bus, its only importer."""
