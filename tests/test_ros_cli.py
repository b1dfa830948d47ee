"""The command-line contract of flexopt node and flexopt robot-sim: --help, bad flags and files
refused in one line with exit status 2, a wait that says what it waits for and ends."""
from __future__ import annotations

import pytest

from flexopt.cli import main

from ros_loop import domain


@pytest.mark.parametrize("command", ["node", "robot-sim"])
def test_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "--domain N" in text and "CYCLONEDDS_URI" in text and "--record FILE.mcap" in text


@pytest.mark.parametrize("args, line", [
    (["node", "stiff-flop-2", "--domain", "999"], "--domain 999: a DDS domain id is 0-232"),
    (["node", "stiff-flop-2", "--domain", "3", "--controller", "oracle"], "--controller 'oracle': choose qp"),
    (["node", "stiff-flop-2", "--domain", "3", "--settings", "/no/such.yaml"], "--settings /no/such.yaml: cannot be read"),
    (["node", "stiff-flop-2", "--domain", "3", "--dt", "0"], "--dt must be > 0"),
    (["node", "no-such-robot", "--domain", "3"], "no-such-robot"),
    (["robot-sim", "retraction", "--domain", "3", "--out", "{tmp}/r"], "is a retraction"),
    (["robot-sim", "insertion", "--domain", "3", "--out", "{tmp}/r", "--timeout", "-1"], "--timeout must be > 0"),
])
def test_bad_input_is_one_line_and_exit_2(args, line, tmp_path, capsys):
    assert main([a.format(tmp=tmp_path) for a in args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("flexopt: error: ") and line in err[0]


def test_settings_must_be_valid(tmp_path, capsys):
    bad = tmp_path / "s.yaml"
    bad.write_text("no_such_setting: 1\n")
    assert main(["node", "stiff-flop-2", "--domain", "3", "--settings", str(bad)]) == 2
    assert "no_such_setting" in capsys.readouterr().err


def test_robot_sim_without_a_node_says_what_it_waits_for_and_gives_up(tmp_path, capsys):
    dom = domain(4)
    assert main(["robot-sim", "insertion", "--domain", str(dom), "--out", str(tmp_path / "r"), "--timeout", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == f"flexopt robot-sim: waiting up to 1 s for flexopt node on DDS domain {dom} (a reply on /flexopt/reply)"
    assert err[-1] == (f"flexopt: error: no reply to hello on /flexopt/reply within 1 s on DDS domain {dom}; is "
                       "`flexopt node` running there (same --domain, same CYCLONEDDS_URI)?")
