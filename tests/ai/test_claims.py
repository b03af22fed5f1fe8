"""`arena claims`: the thesis's claims gathered from several experiments' summaries."""

import json

import pytest

from ai.learners.claims import AT_CEILING, claims_markdown, claims_report, load_summaries
from ai.learners.experiment import mean_interval, verdict
from arena.cli import main


def _summary(name, game, scenario, gains, cgrl_minus_unary, start=0.0):
    """A summary.json of `name` in the shape `experiment.summarize` writes: per-seed gains of each
    learner over its start, and cgrl − unary areas above the start."""
    learners, claims = [], []
    for learner, values in gains.items():
        learners.append({"learner": learner, "start": mean_interval([start, start])})
        difference = mean_interval(values)
        claims.append({"claim": f"`{learner}` ends ahead of its own start", "a": learner, "b": None,
                       "measure": "gain_final", "difference": difference, "verdict": verdict(difference)})
    difference = mean_interval(cgrl_minus_unary)
    claims.append({"claim": "CCs improve the learning rate over unary constraints only", "a": "cgrl", "b": "unary",
                   "measure": "gain_area", "difference": difference, "verdict": verdict(difference)})
    return {"experiment": name, "game": game, "scenario": scenario, "seeds": len(cgrl_minus_unary),
            "learners": learners, "claims": claims}


SOCCER = _summary("soccer-4v4-random", "soccer", "4v4", {"cgrl": [5, 6, 7], "unary": [4, 5, 3]}, [2, 2.1, 1.9])
RTS = _summary("rts-10v10-aggressive", "rts", "10v10", {"cgrl": [-1, 1, 0], "unary": [-3, -2, -4]}, [-2, -2.1, -1.9])
FULL = _summary("rts-10v13-unpredictable", "rts", "10v13", {"cgrl": [0, 0, -1], "unary": [0, 1, -1]}, [0, 1, -1],
                start=10.0)


def test_each_claim_is_tallied_over_the_settings_in_their_order():
    report = claims_report([RTS, SOCCER, FULL])
    assert report["experiments"] == ["soccer-4v4-random", "rts-10v10-aggressive", "rts-10v13-unpredictable"]
    claims = {claim["claim"]: claim for claim in report["claims"]}
    unary = claims["`unary` ends ahead of its own start"]
    assert [row["verdict"] for row in unary["settings"]] == ["holds", "does not hold", AT_CEILING]
    assert unary["counts"] == {"holds": 1, "does not hold": 1, "not resolved": 0, AT_CEILING: 1}
    ccs = claims["CCs improve the learning rate over unary constraints only"]
    assert [row["verdict"] for row in ccs["settings"]] == ["holds", "does not hold", "not resolved"]
    assert ccs["settings"][0]["difference"]["mean"] == pytest.approx(2.0)
    text = claims_markdown(report)
    assert "holds in 1, does not hold in 1, not resolved in 1" in text
    assert "| `soccer-4v4-random` | 3 | +2.00 ± 0.25 | **holds** |" in text


def test_a_start_below_the_ceiling_is_judged_as_any_other():
    # rts-10v10's start is 0: a gain that does not hold is reported as such, not excused.
    claims = {claim["claim"]: claim for claim in claims_report([RTS])["claims"]}
    assert claims["`unary` ends ahead of its own start"]["settings"][0]["verdict"] == "does not hold"


def test_the_command_reads_experiment_folders_and_names_a_missing_summary(tmp_path, capsys):
    for summary in (SOCCER, RTS):
        folder = tmp_path / summary["experiment"]
        folder.mkdir()
        (folder / "summary.json").write_text(json.dumps(summary))
    assert main(["claims", str(tmp_path / "rts-10v10-aggressive"), str(tmp_path / "soccer-4v4-random")]) == 0
    assert "**`cgrl` ends ahead of its own start**" in capsys.readouterr().out
    assert main(["claims", str(tmp_path / "soccer-4v4-random"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["experiments"] == ["soccer-4v4-random"]
    assert main(["claims", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "holds no summary.json" in err
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "summary.json").write_text(json.dumps({"experiment": "chess"}))
    assert main(["claims", str(tmp_path / "bad")]) == 2
    assert "unknown experiment 'chess'" in capsys.readouterr().err
    with pytest.raises(Exception, match="holds no summary.json"):
        load_summaries([tmp_path / "nothing"])
