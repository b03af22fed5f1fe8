"""`arena train --runner ray`: the policy search's rounds and the evaluations on a local two-CPU
Ray cluster give the in-process run's weights, search log, curve and episodes (the optional
``ray`` extra; required when CI=true)."""

from __future__ import annotations

import json

import pytest

from arena.testing.skips import require_modules

require_modules("ray", extra="ray", module=True)

from pathlib import Path  # noqa: E402

from test_league_runners import _assert_same, _results, _setup, kill_mid_round_and_resume  # noqa: E402

from ai.learners.train import train  # noqa: E402

pytestmark = pytest.mark.slow  # starting Ray takes a few seconds


def test_the_search_on_a_local_ray_cluster_gives_the_in_process_run(tmp_path):
    import ray

    from arena.tournament import RayRunner

    here = train(_setup(tmp_path / "here"))
    assert here["search"]["accepted"] == 1
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="error")
    try:
        runner = RayRunner()
        assert runner.workers == 2
        train(_setup(tmp_path / "ray"), runner=runner)
        runner.close()
    finally:
        ray.shutdown()
    _assert_same(_results(tmp_path / "ray"), _results(tmp_path / "here"))


def test_the_cli_trains_on_ray_and_starts_its_own_cluster(tmp_path, capsys):
    from arena.cli import main

    import ray

    out = tmp_path / "cli"
    assert main(["train", "--game", "soccer", "--scenario", "4v4", "--learner", "cgrl", "--opponent", "scripted",
                 "--league", "scripted:1,aggressive:1", "--episodes", "8", "--eval-every", "4", "--eval-matches", "2",
                 "--max-ticks", "40", "--seed", "6", "--set", "fine_tune=search", "--set", "search_matches=2",
                 "--set", "search_sigma=3.0", "--runner", "ray", "--workers", "2", "--out", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["search"] == {"rounds": 2, "accepted": 1}
    assert not ray.is_initialized(), "the command shuts down the cluster it started"
    train(_setup(tmp_path / "here"))
    _assert_same(_results(out), _results(tmp_path / "here"))


@pytest.mark.skipif(not Path("/proc").exists(), reason="reads the process tree from /proc (Linux)")
def test_a_search_killed_mid_round_on_ray_resumes_exactly(tmp_path):
    # Whether the killed command's Ray processes all go is tests/ai/test_experiment_ray_kill.py's
    # (its agents may take a minute to notice); here, that the resumed run ends as if never killed.
    kill_mid_round_and_resume(tmp_path, ["--runner", "ray", "--workers", "2"], workers_must_go=False)
