"""Grid tag, a third game that plugs into Arena from its own folder (see README.md here).

Importing the package registers `tag_v1` with its kit and the `dash` team; Arena imports it when ``ARENA_GAME_PATH``
names this folder (or its parent), or through an ``arena.games`` entry point.
"""

from arena.games import register

from .config import TagConfig
from .kit import TagKit
from .rules import ACTION_NAMES, Tag, TagState

TAG_V1 = register(Tag(), TagKit())

from . import teams  # noqa: E402, F401  (registers `dash`, which imports the rules above)

__all__ = ["ACTION_NAMES", "TAG_V1", "Tag", "TagConfig", "TagKit", "TagState"]
