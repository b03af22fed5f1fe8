"""The `arena` command line: listings, matches, and one-line errors for a user's mistakes."""

import json
import subprocess
import sys

import pytest

from arena.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_listings(capsys):
    code, out, _ = run(capsys, "games")
    assert code == 0 and "rts_v1" in out and "soccer_v1" in out
    code, out, _ = run(capsys, "scenarios", "--game", "rts", "--describe")
    assert code == 0 and "10v13_super" in out and "max_ticks = 500" in out
    code, out, _ = run(capsys, "teams", "--game", "rts")
    assert code == 0 and "random" in out and "process" in out


def test_match_prints_a_table_and_json(capsys, tmp_path):
    code, out, _ = run(capsys, "match", "--game", "rts", "--teams", "random", "random", "--seed", "3",
                       "--max-ticks", "50", "--no-replay")
    assert code == 0 and "draw between random and random" in out and "decision ms" in out
    code, out, _ = run(capsys, "match", "--game", "soccer", "--scenario", "4v4", "--teams", "random", "random",
                       "--max-ticks", "50", "--json", "--no-replay")
    result = json.loads(out)
    assert code == 0 and result["ticks"] == 50 and result["end_reason"] == "max_ticks"
    assert result["winner"] in (0, 1, None) and len(result["score"]) == 2 and "stats" in result


@pytest.mark.parametrize("argv, message", [
    (["match", "--game", "chess", "--teams", "random", "random"], "unknown game 'chess'"),
    (["match", "--game", "rts", "--scenario", "9v9", "--teams", "random", "random"], "unknown rts scenario '9v9'"),
    (["match", "--game", "rts", "--teams", "nonesuch", "random"], "unknown team 'nonesuch'"),
    (["match", "--game", "rts", "--teams", "random(x=1)", "random"], "has no argument 'x'"),
    (["match", "--game", "rts", "--teams", "random", "random", "--max-ticks", "-4"], "max_ticks: must be >= 1"),
    (["scenarios", "--game", "golf"], "unknown game 'golf'"),
])
def test_user_mistakes_are_one_line_errors(capsys, argv, message):
    code, out, err = run(capsys, *argv, *(["--no-replay"] if argv[0] == "match" else []))
    assert code == 2 and message in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_the_console_script_runs(tmp_path):
    out = subprocess.run([sys.executable, "-m", "arena.cli", "match", "--game", "rts", "--teams", "random",
                          "random", "--max-ticks", "5", "--json", "--no-replay"], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout)["ticks"] == 5
