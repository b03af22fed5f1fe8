"""The Ray runner on a local two-CPU Ray (the optional ``ray`` extra; required when CI=true)."""

from __future__ import annotations

from pathlib import Path

import pytest

from arena.testing.skips import require_modules

HERE = Path(__file__).resolve().parent
FAULTY = str(HERE / "faulty_teams.py")

require_modules("ray", extra="ray", module=True)

pytestmark = pytest.mark.slow  # starting Ray takes a few seconds


@pytest.fixture(scope="module")
def ray_local():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="error")
    yield ray
    ray.shutdown()


def _plan(**changes):
    from arena.tournament import plan_from_data

    data = {"name": "t", "game": "soccer", "scenario": "4v4", "teams": ["random", "scripted"], "games": 2, "seed": 3,
            "overrides": {"max_ticks": 30}, "budget": {"tick_ms": 1000.0, "bank_s": 60.0}}
    data.update(changes)
    return plan_from_data(data)


def test_a_two_match_tournament_on_ray_matches_the_serial_one(ray_local, tmp_path):
    from arena.tournament import RayRunner, SerialRunner, run_tournament

    plan = _plan()
    runner = RayRunner()
    assert runner.workers == 2
    on_ray = run_tournament(plan, tmp_path / "ray", runner, progress=False)
    runner.close()  # Ray was started by the fixture: the runner leaves it running
    assert ray_local.is_initialized()
    serial = run_tournament(plan, tmp_path / "serial", SerialRunner(), progress=False)
    assert on_ray["matches_played"] == 2 and on_ray["status"] == "finished"
    assert on_ray["standings"] == serial["standings"] and on_ray["matrix"] == serial["matrix"]
    assert on_ray["runner"] == "ray (2 workers)"
    assert len(list((tmp_path / "ray" / "replays").glob("*.mcap"))) == 2


def test_a_crashed_ray_worker_is_retried_then_its_team_loses(ray_local, tmp_path):
    from arena.tournament import RayRunner, run_tournament
    from arena.tournament.results import read_results

    plan = _plan(teams=["random", "worker_killer"], modules=[FAULTY])
    summary = run_tournament(plan, tmp_path, RayRunner(), progress=False)
    assert summary["matches_failed"] == 2 and summary["status"] == "finished"
    for record in read_results(tmp_path / "results.jsonl"):
        assert record["attempts"] == 2 and record["failed"].startswith("ray: WorkerCrashedError")
        assert record["winner"] == "random"
    assert summary["standings"][0]["team"] == "random"


def test_a_hung_ray_task_is_cancelled_after_the_match_timeout(ray_local, tmp_path):
    import dataclasses
    import time

    from arena.match.runner import TimeBudget
    from arena.tournament import RayRunner, run_tournament
    from arena.tournament.results import read_results

    plan = dataclasses.replace(_plan(teams=["random", "sleeper"], modules=[FAULTY]), budget=TimeBudget(enforce=False))
    started = time.monotonic()
    # 10 s: long enough that, on a loaded machine, the teams are built (and `random` reset) before
    # the timeout, so that it falls on the sleeper's reset, as in a real hang (3 s was not, once,
    # in CI: the timeout fell while the teams were built, when no team is to blame).
    summary = run_tournament(plan, tmp_path, RayRunner(match_timeout_s=10.0), progress=False)
    assert time.monotonic() - started < 150  # the sleeper would hold each attempt for 600 s
    for record in read_results(tmp_path / "results.jsonl"):
        assert record["failed"].startswith("timed out after 10 s") and record["attempts"] == 2
        assert record["winner"] == "random"
    assert summary["standings"][0]["team"] == "random"


def _nice_job_type() -> type:
    """A job that reports the nice value of the process that runs it (a local class: Ray ships it by value)."""
    import dataclasses
    import os

    @dataclasses.dataclass(frozen=True)
    class NiceJob:
        id: str
        out_dir: str
        watch: bool = False

        def execute(self) -> dict:
            return {"id": self.id, "failed": None, "nice": os.nice(0), "pid": os.getpid()}

        def failure(self, reason: str, attempts: int, blame: int | None = None) -> dict:
            return {"id": self.id, "failed": reason, "attempts": attempts}

    return NiceJob


def test_ray_workers_keep_rays_nice_15_unless_told_another(ray_local, tmp_path):
    from arena.tournament import RayRunner

    job_type = _nice_job_type()
    jobs = [job_type(f"j{k}", str(tmp_path)) for k in range(4)]
    default = list(RayRunner().run(jobs))
    assert sorted(record["id"] for record in default) == ["j0", "j1", "j2", "j3"]
    assert {record["nice"] for record in default} == {15}  # Ray's own default for its workers
    told = list(RayRunner(worker_niceness=0).run(jobs))
    assert {record["nice"] for record in told} == {0}
    assert not {record["pid"] for record in told} & {record["pid"] for record in default}
    assert {record["nice"] for record in RayRunner(worker_niceness=5).run(jobs[:1])} == {5}


@pytest.mark.parametrize("niceness", [-1, 20, 1.5, True, "0"])
def test_a_bad_worker_niceness_is_refused_in_one_line(ray_local, niceness):
    from arena.games.base import ArenaError
    from arena.tournament import RayRunner

    with pytest.raises(ArenaError, match=r"^worker_niceness must be None or a nice value from 0 to 19, got "):
        RayRunner(worker_niceness=niceness)


JOB_RUNTIME_ENV_SCRIPT = """
import dataclasses, json, logging, os
import ray
from arena.tournament import RayRunner

@dataclasses.dataclass(frozen=True)
class EnvJob:
    id: str
    out_dir: str
    watch: bool = False

    def execute(self):
        return {"id": self.id, "failed": None, "nice": os.nice(0), "env": os.environ.get("ARENA_TEST_JOB_ENV")}

    def failure(self, reason, attempts, blame=None):
        return {"id": self.id, "failed": reason, "attempts": attempts}

ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR,
         runtime_env={"env_vars": {"ARENA_TEST_JOB_ENV": "from the job"}})
print(json.dumps(list(RayRunner(worker_niceness=0).run([EnvJob("j", ".")]))))
ray.shutdown()
"""


def test_the_workers_niceness_is_merged_with_the_jobs_runtime_env(tmp_path):
    # Its own Ray (another process): the module's Ray was started without a runtime env.
    import json
    import os
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", JOB_RUNTIME_ENV_SCRIPT], cwd=tmp_path, capture_output=True,
                          text=True, timeout=180, env={**os.environ, "PYTHONPATH": str(HERE.parent.parent)})
    assert done.returncode == 0, done.stderr[-2000:]
    [record] = json.loads(done.stdout.strip().splitlines()[-1])
    assert record["failed"] is None and record["nice"] == 0 and record["env"] == "from the job"
