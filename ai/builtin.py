"""Imports every built-in team module so that each registers itself."""

import ai.random_team  # noqa: F401
