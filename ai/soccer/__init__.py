"""The built-in soccer teams: `aggressive`, `defensive` and `scripted` (`random` is shared).

`ai.builtin` imports each module, which registers its team; `tactics` holds the shared geometry
(a canonical view in which every team attacks east, lanes, shots and steps).
"""
