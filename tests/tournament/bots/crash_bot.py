"""A subprocess bot that crashes as soon as it is started (exit status 3)."""

import sys

print("crash_bot: crashing on purpose", file=sys.stderr, flush=True)
sys.exit(3)
