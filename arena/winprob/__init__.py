"""Win probability: team 0's chance of winning from a game state, per game and scenario.

    from arena import winprob
    model = winprob.shipped("rts")                      # or winprob.load("my_model.npz")
    predict = model.predictor(scenario, config, teams=(spec0, spec1))  # one match's; WinProbError if no such model
    p = predict(state)                                  # team 0's expected score: win 1, draw 1/2
    winprob.shipped_predictor(game, scenario, config, teams)  # or None when Arena ships no model for it

Each game's features live in its kit (`arena/games/<game>/winprob.py`); fitting (`arena.winprob.fit`,
scikit-learn, the `winprob` extra) and scoring (`arena.winprob.evaluate`) read replays.  Nothing
imported here needs scikit-learn: models are evaluated in numpy.
"""

from arena.winprob.model import (
    MODEL_FORMAT,
    PRIOR_FEATURES,
    SHIPPED_DIR,
    Boosted,
    Calibrated,
    Predictor,
    ScenarioModel,
    TeamPrior,
    WinProbError,
    WinProbModel,
    config_digest,
    kit,
    load,
    shipped,
    shipped_predictor,
)

__all__ = [
    "MODEL_FORMAT", "PRIOR_FEATURES", "SHIPPED_DIR", "Boosted", "Calibrated", "Predictor", "ScenarioModel", "TeamPrior", "WinProbError",
    "WinProbModel", "config_digest", "kit", "load", "shipped", "shipped_predictor",
]
