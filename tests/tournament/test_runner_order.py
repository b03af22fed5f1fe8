"""The pool and Ray runners start the jobs that declare a cost longest first (the tail of a run
of unequal jobs); ties and jobs without a cost keep their order; an experiment's runs cost what
they have left to play."""

from __future__ import annotations

import json
from pathlib import Path

from order_jobs import StampJob

from ai.learners.experiment import TrainJob, plan_experiment
from arena.tournament.runners import PoolRunner, longest_first


def test_longest_first_orders_by_cost_and_keeps_ties_and_costless_jobs_in_order(tmp_path):
    jobs = [StampJob("a", str(tmp_path), 1), StampJob("b", str(tmp_path), 5), StampJob("c", str(tmp_path), 1),
            StampJob("d", str(tmp_path), 9)]
    assert [job.id for job in longest_first(jobs)] == ["d", "b", "a", "c"]
    plain = [StampJob(name, str(tmp_path)) for name in "xyz"]
    assert longest_first(plain) == plain


def test_a_one_worker_pool_starts_the_costliest_job_first(tmp_path):
    jobs = [StampJob(f"j{k}", str(tmp_path), cost) for k, cost in enumerate((2, 7, 3, 7, 1))]
    with PoolRunner(1) as pool:
        records = sorted(pool.run(jobs), key=lambda record: record["at"])
    assert [record["id"] for record in records] == ["j1", "j3", "j2", "j0", "j4"]


def test_a_training_run_costs_the_matches_it_has_left(tmp_path):
    plan = plan_experiment("soccer-4v4-random", tmp_path, "smoke", ("cgrl",))
    setup = plan.run_setups({})[0]
    fresh = TrainJob(setup)
    # 4 episodes, evaluated every 2 (episode 0, 2 and 4), 2 evaluation + 2 selection matches each.
    assert (setup.episodes, setup.eval_every, setup.eval_matches, setup.select_matches) == (4, 2, 2, 2)
    assert fresh.cost == 4 + 3 * 4
    Path(setup.out).mkdir(parents=True)
    (Path(setup.out) / "run.json").write_text(json.dumps({"episode": 2}))
    assert fresh.cost == 2 + 1 * 4 and TrainJob(setup, force=True).cost == 16
