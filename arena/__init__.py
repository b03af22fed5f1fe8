"""Arena: a headless, tick-based game server for multi-agent AI."""

__version__ = "0.1.0"
