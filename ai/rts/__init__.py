"""The built-in RTS teams: `aggressive`, `unpredictable`, `defensive` and `scripted`.

`ai.builtin` imports each module, which registers its team; `tactics` holds the shared geometry.
"""
