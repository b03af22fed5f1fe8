"""Imports every built-in team module so that each registers itself."""

import ai.random_team  # noqa: F401
import ai.process  # noqa: F401
import ai.sandbox.team  # noqa: F401
import ai.rts.aggressive  # noqa: F401
import ai.rts.defensive  # noqa: F401
import ai.rts.unpredictable  # noqa: F401
import ai.soccer.aggressive  # noqa: F401
import ai.soccer.defensive  # noqa: F401
import ai.soccer.scripted  # noqa: F401
import ai.rts.scripted  # noqa: F401
import ai.learners.teams  # noqa: F401
import ai.human  # noqa: F401
