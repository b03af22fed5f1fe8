"""Untrusted bots: bot folders (`ai.sandbox.manifest`), the sandbox every one of their processes
runs in (`ai.sandbox.jail`, `ai.sandbox.seccomp`) and the `bot(path=DIR)` team (`ai.sandbox.team`)."""
