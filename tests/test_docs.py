"""The docs runner (tests/doccmds.py) on small docs written here, never the real ones (`make docs-test` runs those)."""
from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from tests import doccmds
from tests.doccmds import Command, DocError, Knob, extract, knob_rows, rewrite

FENCE = "```"

TABLE = """
| knob | in CI | appended to | what |
| --- | --- | --- | --- |
| `--iterations N` | 2 | | evaluations |
| `--repeats N` | 2 | | flights |
| `--top N`, `--top-k K` | 1 | | findings |
| `--viz serve KEEP_S` | 1 | | seconds |
| `ITER=N` | 2 | `make ar`, `make compare` | evaluations |
| `SEEDS=N` | 1 | `make compare` | seeds |
"""


def doc(*blocks: str, prose: str = "Some words.") -> str:
    """A Markdown doc of prose and the given blocks (each `info\\nline\\nline`)."""
    parts = [f"# A doc\n\n{prose}\n"]
    for block in blocks:
        info, _, body = block.partition("\n")
        parts.append(f"{FENCE}{info}\n{body}\n{FENCE}\n")
    return "\n".join(parts)


def texts(commands: list[Command]) -> list[str]:
    """The commands as written."""
    return [c.text for c in commands]


def test_only_sh_blocks_are_commands():
    text = doc("sh\necho one", "text\necho synopsis DB [--campaign ID]", "\necho untagged",
               "python\nprint('no')", "sh\necho two")
    assert texts(extract(text, "d.md")) == ["echo one", "echo two"]


def test_lines_joined_comments_and_blanks_dropped_line_numbers_kept():
    text = "intro\n\n```sh\n# a comment line\n\necho a \\\n    b \\\n    c   # trailing stays\n  echo d\n```\n"
    commands = extract(text, "d.md")
    assert texts(commands) == ["echo a b c   # trailing stays", "echo d"]
    assert [c.line for c in commands] == [6, 9]
    assert [c.where for c in commands] == ["d.md:6", "d.md:9"]


def test_a_comment_ending_in_a_backslash_goes_on_nothing():
    text = doc("sh\n# see below \\\necho a   # or b \\\necho c")
    assert texts(extract(text, "d.md")) == ["echo a   # or b \\", "echo c"]


def test_a_hash_inside_quotes_or_a_word_is_not_a_comment():
    assert doccmds.split_comment("echo '# not' a#b \"#x\"  # yes") == ("echo '# not' a#b \"#x\"", "# yes")


def test_skips_carry_their_reason_and_are_printed(capsys):
    text = doc("sh\nrerun flight.rrd   # not run by CI: opens the Rerun viewer\n"
               "make test   # the suite; not run by CI: CI runs it as its own step\necho runs  # not run by me")
    commands = extract(text, "d.md")
    assert [c.skip_reason for c in commands] == ["opens the Rerun viewer", "CI runs it as its own step", None]
    doccmds.print_list(commands)
    out = capsys.readouterr().out
    assert "skipped d.md:6: rerun flight.rrd (opens the Rerun viewer)" in out
    assert "skipped d.md:7: make test (CI runs it as its own step)" in out
    assert "run d.md:8: echo runs" in out


def test_assignments_set_the_later_commands_of_the_doc():
    text = doc("sh\necho before\nAC=../shared/a PX4=\"../shared/p x\"   # or your own\necho $AC",
               "sh\nAC=$PWD/other\necho $AC $PX4\nFOO=1 echo not-an-assignment")
    commands = extract(text, "d.md")
    assert texts(commands) == ["echo before", "echo $AC", "echo $AC $PX4", "FOO=1 echo not-an-assignment"]
    assert commands[0].env == ()
    assert commands[1].env == (("AC", "../shared/a"), ("PX4", '"../shared/p x"'))
    assert commands[2].env == (("PX4", '"../shared/p x"'), ("AC", "$PWD/other"))
    assert doccmds.script(commands[2]) == 'export PX4="../shared/p x"\nexport AC=$PWD/other\necho $AC $PX4\n'
    assert extract(doc("sh\necho $AC"), "other.md")[0].env == ()      # a doc's variables stay in that doc


def test_knob_table_read_from_the_doc():
    knobs = knob_rows(doc("sh\necho x", prose="The knobs:\n" + TABLE), "d.md")
    assert [(k.pattern, k.value, k.appended_to) for k in knobs] == [
        ("--iterations N", 2, ()), ("--repeats N", 2, ()), ("--top N", 1, ()), ("--top-k K", 1, ()),
        ("--viz serve KEEP_S", 1, ()), ("ITER=N", 2, ("ar", "compare")), ("SEEDS=N", 1, ("compare",))]
    assert knob_rows("| knob | value |\n| --- | --- |\n| `--x N` | 2 |\n", "d.md") == []   # not a knob table


@pytest.mark.parametrize("row, problem", [
    ("| `--iterations N` | many | |", "a number in its in CI cell"),
    ("| --iterations N | 2 | |", "`PATTERN` in its knob cell"),
    ("| `iterations` | 2 | |", "neither `--flag N`"),
    ("| `--repeats N` | 2 | `make ar` |", "only a `NAME=N` knob is appended"),
])
def test_a_malformed_knob_row_is_named(row, problem):
    with pytest.raises(DocError, match=f"d.md:3: .*{problem}"):
        knob_rows(f"| knob | in CI | appended to |\n| --- | --- | --- |\n{row}\n", "d.md")


@pytest.mark.parametrize("code, expected", [
    ("cpsdiff search --iterations 100 --seed 1", "cpsdiff search --iterations 2 --seed 1"),
    ("cpsdiff search --iterations 1", "cpsdiff search --iterations 1"),                # never raised
    ("cpsdiff fly --repeats=5 --promote-repeats 3", "cpsdiff fly --repeats=2 --promote-repeats 3"),
    ("cpsdiff promote x.db --top 5 --top-k 4", "cpsdiff promote x.db --top 1 --top-k 1"),
    ("cpsdiff fly --viz serve 60 --mission m", "cpsdiff fly --viz serve 1 --mission m"),
    ("cpsdiff fly --viz serve", "cpsdiff fly --viz serve"),
    ("make ar", "make ar ITER=2"),
    ("make ar REAL=1 AC=$AC", "make ar REAL=1 AC=$AC ITER=2"),
    ("make compare ITER=100 SEEDS=5", "make compare ITER=2 SEEDS=1"),
    ("make compare ITER=1", "make compare ITER=1 SEEDS=1"),
    ("make demo", "make demo"),
    ("make ar && make compare", "make ar ITER=2 && make compare ITER=2 SEEDS=1"),
    ("echo make ar", "echo make ar"),
    ("make ar 2>&1 | tee log", "make ar 2>&1 ITER=2 | tee log"),
])
def test_knob_rewrites(code, expected):
    knobs = knob_rows(TABLE, "t.md")
    assert rewrite(code, knobs) == expected


def test_rewrites_leave_the_trailing_comment_and_skips_alone():
    knobs = [Knob("ITER=N", 2, ("ar",)), Knob("--iterations N", 2)]
    text = doc("sh\nmake ar    # or: make random --iterations 9\n"
               "cpsdiff search --iterations 9   # not run by CI: a reason")
    made, skipped = extract(text, "d.md", knobs)
    assert made.run_text == "make ar ITER=2    # or: make random --iterations 9" and made.rewritten
    assert skipped.run_text == skipped.text and not skipped.rewritten


def write_doc(tmp_path: Path, *blocks: str) -> Path:
    """A doc with the blocks, then the knob table, in tmp_path."""
    path = tmp_path / "doc.md"
    path.write_text(doc(*blocks) + "\nKnobs:\n" + TABLE)
    return path


def run_main(path: Path, *args: str) -> int:
    """The runner's command line on one fed doc, its knob table from that doc."""
    return doccmds.main(["--knobs", str(path), *args, str(path)])


def test_a_broken_command_fails_the_run_and_is_named(tmp_path, capsys):
    path = write_doc(tmp_path, "sh\n.venv/bin/cpsdiff fly --scenario scenarios/nosuch.yaml\nfalse\necho still-runs")
    assert run_main(path) == 1
    out = capsys.readouterr().out
    summary = out[out.index("summary:"):]
    assert "FAILED 2" in summary and "doc.md:6: .venv/bin/cpsdiff fly --scenario scenarios/nosuch.yaml" in summary
    assert "FAILED 1" in summary and "doc.md:7: false" in summary
    assert "doc.md:8: echo still-runs" in summary and "1 ok, 2 failed, 0 skipped" in summary
    assert "scenarios/nosuch.yaml" in out[:out.index("summary:")].split("last 40 lines")[1]   # the log's tail


def test_commands_that_succeed_exit_0_in_a_copy(tmp_path, capsys):
    probe = "results/doccmds-probe-" + str(os.getpid())
    path = write_doc(tmp_path,
                     "sh\nNAME=hello\ntest \"$NAME\" = hello\ntest -f scenarios/fig3.yaml -a -f tests/test_docs.py\n"
                     f"test -L .venv && ! make -n demo | grep -q pip\nmkdir -p results && touch {probe}\n"
                     f"test -f {probe}\n"
                     ".venv/bin/python -c \"import harness, sys; "
                     f"sys.exit(harness.__file__.startswith('{doccmds.ROOT}/'))\"   # the copy's code\n"
                     "cpsdiff search --iterations 100 | true     # rewritten, and no cpsdiff on PATH needed\n"
                     "viewer   # not run by CI: no such program")
    assert run_main(path) == 0
    out = capsys.readouterr().out
    assert "in CI: cpsdiff search --iterations 2 | true" in out
    assert "skipped" in out and "(no such program)" in out
    assert "7 ok, 0 failed, 1 skipped" in out
    assert not (doccmds.ROOT / probe).exists()          # the copy's results/, not the checkout's


def test_each_doc_starts_from_a_fresh_copy(tmp_path, capsys):
    first = write_doc(tmp_path, "sh\nmkdir -p results && touch results/mine\ntest -f results/mine")
    second = tmp_path / "second.md"
    second.write_text(doc("sh\ntest ! -e results/mine"))
    assert doccmds.main(["--knobs", str(first), str(first), str(second)]) == 0
    assert "3 ok, 0 failed" in capsys.readouterr().out


def test_shared_beside_the_copy_is_the_real_one(tmp_path):
    shared = (doccmds.ROOT.parent / "shared").resolve()
    if not shared.exists():
        pytest.skip("no ../shared beside this checkout")
    copy = doccmds.make_copy(doccmds.ROOT, tmp_path)
    assert (copy / ".." / "shared").resolve() == shared
    assert (copy / "README.md").stat().st_mtime == (doccmds.ROOT / "README.md").stat().st_mtime


def test_a_command_past_its_time_limit_is_ended_with_its_group(tmp_path, capsys):
    pidfile = tmp_path / "pid"
    path = write_doc(tmp_path, f"sh\nsleep 60 & echo $! > {pidfile}; wait")
    start = time.monotonic()
    assert run_main(path, "--timeout", "1") == 1
    assert time.monotonic() - start < 20
    assert "FAILED timeout" in capsys.readouterr().out
    pid = int(pidfile.read_text())
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail(f"the command's background sleep {pid} is still running")


def test_list_runs_nothing_and_only_selects(tmp_path, capsys):
    path = write_doc(tmp_path, "sh\ntouch should-not-exist\nmake ar   # one campaign")
    assert run_main(path, "--list", "--only", "make") == 0
    out = capsys.readouterr().out
    assert "should-not-exist" not in out
    assert "doc.md:7: make ar   # one campaign\n" in out and "in CI: make ar ITER=2   # one campaign" in out


def test_bad_input_is_one_line_exit_2(tmp_path, capsys):
    path = tmp_path / "doc.md"
    path.write_text(doc("sh\necho hi"))
    assert run_main(path) == 2
    assert "no table with the columns `knob` and `in CI`" in capsys.readouterr().err
    assert doccmds.main(["--knobs", str(write_doc(tmp_path, "sh\ntrue")), str(tmp_path / "missing.md")]) == 2
    assert "missing.md: cannot read" in capsys.readouterr().err
