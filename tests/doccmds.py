"""The docs are tests: run every command of README.md and docs/*.md as written, from a throw-away copy.

    .venv/bin/python -m tests.doccmds [--list] [--only PATTERN] [--knobs FILE] [--timeout S] [--keep] [DOC ...]

A command is a line of a fenced code block whose info string is `sh` (blocks of synopses and
output are `text`), joined with its backslash-continued lines; blank lines and `# comment` lines
are not commands. A command whose trailing comment says `not run by CI: REASON` is skipped (and
printed with its reason); a command that is only `NAME=value ...` sets those variables for the
later commands of its doc. Campaign sizes are shrunk by the knob table of docs/testing.md (the
single source of the rewrites); every rewritten command is printed next to the original.

Commands run in doc order with `bash -c`, each doc's from a fresh copy of the repository's tracked
and untracked (not ignored) files and built C modules, with `.venv` and `../shared` linked to the real ones and
the copy first on PYTHONPATH, so a developer's own results/ and runs/ are never touched and the
code run is the copy's. Exit status 1 if a command failed, 2 on bad input.
"""
from __future__ import annotations

import argparse
import importlib.machinery
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

ROOT = Path(__file__).resolve().parents[1]
SKIP_MARK = "not run by CI:"
DEFAULT_TIMEOUT_S = 20 * 60
TAIL_LINES = 40
OPERATORS = ("&&", "||", ";;", ";", "|", "&")
_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_NUMBER = r"\d+(?:\.\d+)?"


class DocError(Exception):
    """Bad input (a missing doc, a malformed knob table): one line, exit 2."""


@dataclass(frozen=True)
class Command:
    """One command of a doc: where it is, as written, as CI runs it, and the doc's variables before it."""

    doc: str
    line: int
    text: str
    run_text: str
    skip_reason: str | None = None
    env: tuple[tuple[str, str], ...] = ()

    @property
    def where(self) -> str:
        """`doc:line`, as the runner prints it."""
        return f"{self.doc}:{self.line}"

    @property
    def rewritten(self) -> bool:
        """Whether a knob changed the command."""
        return self.run_text != self.text


@dataclass(frozen=True)
class Knob:
    """A knob table row: pattern (`--flag N`, `--viz serve KEEP_S`, `NAME=N`), CI value, make targets it is added to."""

    pattern: str
    value: float
    appended_to: tuple[str, ...] = ()

    @property
    def variable(self) -> str | None:
        """The make variable of a `NAME=N` knob (None for a flag)."""
        m = re.fullmatch(rf"({_NAME})=\S+", self.pattern)
        return m.group(1) if m else None


@dataclass(frozen=True)
class Token:
    """A shell word or operator of a command's code, with its place in the text."""

    start: int
    end: int
    text: str

    @property
    def operator(self) -> bool:
        """Whether the token separates commands (`&&`, `|`, `;`, ...)."""
        return self.text in OPERATORS


@dataclass(frozen=True)
class Result:
    """How one command ended (`ok`, `failed`, `timeout`, `interrupted`, `skipped`): exit status, wall time, log."""

    command: Command
    status: str
    rc: int | None = None
    wall_s: float = 0.0
    log: Path | None = None


# -- reading a doc -------------------------------------------------------------------------------

def split_comment(text: str) -> tuple[str, str]:
    """(code, comment) of one shell line: the comment starts at a `#` that begins a word outside quotes."""
    quote: str | None = None
    escaped = False
    for i, ch in enumerate(text):
        if escaped:
            escaped = False
        elif ch == "\\" and quote != "'":
            escaped = True
        elif quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or text[i - 1].isspace()):
            return text[:i].rstrip(), text[i:]
    return text.rstrip(), ""


def operator_at(code: str, i: int) -> str | None:
    """The operator that starts at code[i], if any (`&` of a redirection such as `2>&1` or `&>` is not one)."""
    op = next((o for o in OPERATORS if code.startswith(o, i)), None)
    if op == "&" and ((i > 0 and code[i - 1] in "<>") or code.startswith("&>", i)):
        return None
    return op


def tokens(code: str) -> list[Token]:
    """The words (quotes kept as written) and operators of a comment-free shell line."""
    out: list[Token] = []
    i, n = 0, len(code)
    while i < n:
        if code[i].isspace():
            i += 1
            continue
        op = operator_at(code, i)
        if op:
            out.append(Token(i, i + len(op), op))
            i += len(op)
            continue
        start, quote = i, None
        while i < n:
            ch = code[i]
            if quote:
                if ch == "\\" and quote == '"':
                    i += 1
                elif ch == quote:
                    quote = None
            elif ch == "\\":
                i += 1
            elif ch in "'\"":
                quote = ch
            elif ch.isspace() or operator_at(code, i):
                break
            i += 1
        out.append(Token(start, min(i, n), code[start:i]))
    return out


def assignments(code: str) -> tuple[tuple[str, str], ...] | None:
    """The (NAME, value as written) pairs of a line that is only `NAME=value ...`, else None."""
    words = tokens(code)
    if not words or any(w.operator or not re.match(rf"{_NAME}=", w.text) for w in words):
        return None
    return tuple(tuple(w.text.split("=", 1)) for w in words)  # type: ignore[misc]


def sh_lines(text: str) -> list[tuple[int, str]]:
    """(line number, text) of every line inside the doc's ```sh fenced blocks, in order."""
    out: list[tuple[int, str]] = []
    fence: str | None = None
    is_sh = False
    for number, line in enumerate(text.splitlines(), start=1):
        m = re.match(r"^ {0,3}(`{3,}|~{3,})\s*([^\s`]*)", line)
        if fence is None:
            if m:
                fence, is_sh = m.group(1), m.group(2).lower() == "sh"
            continue
        if m and m.group(1)[0] == fence[0] and len(m.group(1)) >= len(fence) and not line.strip(fence[0]).strip():
            fence = None
            continue
        if is_sh:
            out.append((number, line))
    return out


def logical_lines(lines: Sequence[tuple[int, str]]) -> list[tuple[int, str]]:
    """The lines joined with their backslash-continued lines: (first line number, one-line text)."""
    out: list[tuple[int, str]] = []
    pending: tuple[int, str] | None = None
    for number, line in lines:
        if pending is not None:
            joined = (pending[0], pending[1] + " " + line.strip())
        else:
            joined = (number, line.strip())
        code, comment = split_comment(joined[1])
        if not comment and code.endswith("\\") and not code.endswith("\\\\"):   # a comment's \ goes on nothing
            pending = (joined[0], joined[1][:-1].rstrip())
            continue
        pending = None
        out.append(joined)
    if pending is not None:
        out.append(pending)
    return out


def skip_reason(comment: str) -> str | None:
    """The reason after `not run by CI:` in a trailing comment, or None when CI runs the command."""
    at = comment.find(SKIP_MARK)
    if at < 0:
        return None
    return comment[at + len(SKIP_MARK):].strip() or "no reason given"


def extract(text: str, doc: str, knobs: Sequence[Knob] = ()) -> list[Command]:
    """The commands of one doc's text, in order, each with the doc's variables set before it and its CI form."""
    out: list[Command] = []
    env: tuple[tuple[str, str], ...] = ()
    for number, line in logical_lines(sh_lines(text)):
        code, comment = split_comment(line)
        if not code:
            continue
        reason = skip_reason(comment)
        assigned = assignments(code)
        if assigned is not None and reason is None:
            env = tuple((k, v) for k, v in env if k not in dict(assigned)) + assigned
            continue
        run_text = line if reason else rewrite(code, knobs) + line[len(code):]
        out.append(Command(doc, number, line, run_text, reason, env))
    return out


# -- the knob table ------------------------------------------------------------------------------

def table_cells(row: str) -> list[str]:
    """The cells of one Markdown table row (`\\|` is a pipe inside a cell)."""
    inner = row.strip().removeprefix("|").removesuffix("|")
    return [c.replace("\\|", "|").strip() for c in re.split(r"(?<!\\)\|", inner)]


def code_spans(cell: str) -> list[str]:
    """The `code` spans of a cell."""
    return re.findall(r"`([^`]+)`", cell)


def knob_rows(text: str, source: str) -> list[Knob]:
    """The knobs of every table of `text` whose header has the columns `knob` and `in CI`."""
    knobs: list[Knob] = []
    lines = text.splitlines()
    for i, line in enumerate(lines[:-1]):
        if not line.lstrip().startswith("|") or not re.match(r"^\s*\|?[\s:|-]+$", lines[i + 1]):
            continue
        header = [c.lower() for c in table_cells(line)]
        if "knob" not in header or "in ci" not in header:
            continue
        col_knob, col_ci = header.index("knob"), header.index("in ci")
        col_app = header.index("appended to") if "appended to" in header else None
        for number, row in enumerate(lines[i + 2:], start=i + 3):
            if not row.lstrip().startswith("|"):
                break
            knobs.extend(knob_row(table_cells(row), col_knob, col_ci, col_app, f"{source}:{number}"))
    return knobs


def knob_row(cells: list[str], col_knob: int, col_ci: int, col_app: int | None, where: str) -> list[Knob]:
    """The knobs of one table row (a cell may name several patterns), checked; DocError naming the row."""
    if len(cells) <= max(col_knob, col_ci, col_app or 0):
        raise DocError(f"{where}: knob table row has too few cells")
    patterns = code_spans(cells[col_knob])
    value = re.search(_NUMBER, cells[col_ci])
    if not patterns or not value:
        raise DocError(f"{where}: a knob row needs `PATTERN` in its knob cell and a number in its in CI cell")
    targets = tuple(s.split()[-1] for s in code_spans(cells[col_app])) if col_app is not None else ()
    out = []
    for p in patterns:
        knob = Knob(p, float(value.group()), targets)
        if not (knob.variable or re.fullmatch(r"--\S+(?: \S+)* [A-Z][A-Z0-9_]*", p)):
            raise DocError(f"{where}: knob {p!r} is neither `--flag N` (a placeholder in capitals last) nor `NAME=N`")
        if targets and not knob.variable:
            raise DocError(f"{where}: only a `NAME=N` knob is appended to make targets, not {p!r}")
        out.append(knob)
    return out


def load_knobs(path: Path) -> list[Knob]:
    """The knob table of a doc (docs/testing.md); DocError if it has none."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DocError(f"{path}: cannot read the knob table: {exc.strerror}") from None
    knobs = knob_rows(text, shown(path))
    if not knobs:
        raise DocError(f"{shown(path)}: no table with the columns `knob` and `in CI`")
    return knobs


def number_text(x: float) -> str:
    """A knob value as a command takes it: 2, not 2.0."""
    return str(int(x)) if x == int(x) else f"{x:g}"


def shrunk(match: re.Match[str], ci: float) -> str:
    """The matched `prefix<sep>N` with N replaced by min(N, ci): a knob never raises a smaller value."""
    return match.group(1) + number_text(min(float(match.group(2)), ci))


def knob_regex(knob: Knob) -> re.Pattern[str]:
    """The regex that finds a knob's number in a command: group 1 up to the number, group 2 the number."""
    if knob.variable:
        return re.compile(rf"(?<!\S)({re.escape(knob.variable)}=)({_NUMBER})(?![^\s;&|])")
    words = knob.pattern.split()[:-1]
    prefix = r"\s+".join(map(re.escape, words)) + (r"(?:\s+|=)" if len(words) == 1 else r"\s+")
    return re.compile(rf"(?<![\w-])({prefix})({_NUMBER})(?![\w.])")


def make_calls(code: str) -> list[tuple[list[str], int]]:
    """Each `make` invocation of a command: its words after `make`, and the text offset where it ends."""
    calls: list[tuple[list[str], int]] = []
    words: list[Token] | None = None
    at_start = True
    for tok in tokens(code) + [Token(len(code), len(code), ";")]:
        if tok.operator:
            if words is not None:
                calls.append(([w.text for w in words[1:]], words[-1].end))
            words, at_start = None, True
            continue
        if at_start and os.path.basename(tok.text) == "make":
            words = [tok]
        elif words is not None:
            words.append(tok)
        at_start = False
    return calls


def appended(code: str, knobs: Sequence[Knob]) -> str:
    """The command with `NAME=CI` added to each make invocation of a listed target that does not set NAME."""
    inserts: list[tuple[int, str]] = []
    for args, end in make_calls(code):
        targets = [a for a in args if not a.startswith("-") and "=" not in a]
        given = {a.split("=", 1)[0] for a in args if "=" in a}
        extra = [f"{k.variable}={number_text(k.value)}" for k in knobs
                 if k.variable and k.variable not in given and set(targets) & set(k.appended_to)]
        if extra:
            inserts.append((end, " " + " ".join(extra)))
    for end, text in sorted(inserts, reverse=True):
        code = code[:end] + text + code[end:]
    return code


def rewrite(code: str, knobs: Sequence[Knob]) -> str:
    """A command's code as CI runs it: every knob's number shrunk, make variables appended."""
    for knob in knobs:
        code = knob_regex(knob).sub(lambda m, ci=knob.value: shrunk(m, ci), code)
    return appended(code, knobs)


# -- the copy ------------------------------------------------------------------------------------

def repo_files(repo: Path) -> list[str]:
    """The files a copy holds: tracked and untracked-but-not-ignored (uncommitted work is tested too)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=repo,
                             capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        raise DocError(f"{repo}: not a git work tree, cannot list its files ({exc})") from None
    return sorted({f for f in out.decode().split("\0") if f and os.path.lexists(repo / f)})


def built_modules(repo: Path) -> list[str]:
    """The compiled extension modules built in the work tree (ignored by git, but the code CI runs)."""
    out = subprocess.run(["git", "ls-files", "-z", "--others", "--ignored", "--exclude-standard", "--directory"],
                         cwd=repo, capture_output=True, check=True).stdout
    suffixes = tuple(importlib.machinery.EXTENSION_SUFFIXES)
    return sorted(f for f in out.decode().split("\0") if f.endswith(suffixes) and (repo / f).is_file())


def make_copy(repo: Path, tmp: Path) -> Path:
    """TMP/<repo name>/: the repository's files and built modules (mtimes kept), .venv linked; TMP/shared."""
    copy = tmp / repo.name
    for name in repo_files(repo) + built_modules(repo):
        dest = copy / name
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(repo / name, dest, follow_symlinks=False)
    if (repo / ".venv").exists():
        (copy / ".venv").symlink_to((repo / ".venv").resolve())
    shared = (repo.parent / "shared").resolve()
    if shared.exists() and not (tmp / "shared").exists():
        (tmp / "shared").symlink_to(shared)
    return copy


def check_no_reinstall(copy: Path) -> None:
    """DocError unless `make -n demo` in the copy leaves .venv alone (its stamp newer than its prerequisites)."""
    if not (copy / "Makefile").exists() or not (copy / ".venv").exists():
        return
    dry = subprocess.run(["make", "-n", "demo"], cwd=copy, capture_output=True, text=True)
    if "pip" in dry.stdout:
        raise DocError("the copy would reinstall .venv (make -n demo runs pip: its stamp is older than "
                       "pyproject.toml, setup.py or a .c file); run `make setup` first")


# -- running -------------------------------------------------------------------------------------

def copy_env(copy: Path) -> dict[str, str]:
    """The environment of the commands: the copy's packages first on PYTHONPATH, ahead of .venv's editable
    install (which points at the checkout), so every process runs the copied code, not files edited meanwhile."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(copy)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return env


def script(command: Command) -> str:
    """The `bash -c` script of a command: its doc's variables exported, then the command as CI runs it."""
    exports = [f"export {name}={value}" for name, value in command.env]
    return "\n".join(exports + [command.run_text]) + "\n"


def log_name(index: int, command: Command) -> str:
    """A command's log file name: its place in the run, doc and line."""
    doc = re.sub(r"[^A-Za-z0-9.]+", "-", command.doc).strip("-")
    return f"{index:03d}-{doc}-{command.line}.log"


def end_group(proc: subprocess.Popen, grace_s: float = 5.0) -> None:
    """SIGTERM the command's process group, SIGKILL what is left after `grace_s`: nothing is left behind."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            return
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline:
            proc.poll()                     # reap the command itself: a zombie still counts in its group
            try:
                os.killpg(proc.pid, 0)
            except (ProcessLookupError, PermissionError):
                return
            time.sleep(0.1)


def run_one(command: Command, cwd: Path, env: dict[str, str], log: Path, timeout_s: float) -> Result:
    """Run one command with `bash -c` in its own process group, output to `log`, ended after `timeout_s` or Ctrl-C."""
    start = time.monotonic()
    with open(log, "w", encoding="utf-8") as out:
        out.write(f"# {command.where}\n{script(command)}# ----\n")
        out.flush()
        proc = subprocess.Popen(["bash", "-c", script(command)], cwd=cwd, env=env, stdin=subprocess.DEVNULL,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            rc = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            end_group(proc)
            proc.wait()
            return Result(command, "timeout", None, time.monotonic() - start, log)
        except KeyboardInterrupt:
            end_group(proc)
            proc.wait()
            return Result(command, "interrupted", None, time.monotonic() - start, log)
        end_group(proc)       # what the command left running in the background
    return Result(command, "ok" if rc == 0 else "failed", rc, time.monotonic() - start, log)


def tail(path: Path, n: int = TAIL_LINES) -> str:
    """The last `n` lines of a log."""
    return "\n".join(path.read_text(encoding="utf-8", errors="replace").splitlines()[-n:])


def failed(result: Result) -> bool:
    """Whether the result fails the run (an exit status other than 0, a timeout, Ctrl-C)."""
    return result.status in ("failed", "timeout", "interrupted")


def status_text(result: Result) -> str:
    """ok, FAILED rc, FAILED timeout, FAILED interrupted or skipped."""
    if result.status == "failed":
        return f"FAILED {result.rc}"
    return f"FAILED {result.status}" if failed(result) else result.status


def announce(command: Command, verb: str) -> None:
    """Print a command as found and, when a knob changed it, as CI runs it; a skip with its reason."""
    if command.skip_reason is not None:
        print(f"skipped {command.where}: {split_comment(command.text)[0]} ({command.skip_reason})", flush=True)
        return
    print(f"{verb} {command.where}: {command.text}", flush=True)
    if command.rewritten:
        print(f"{' ' * len(verb)}   in CI: {command.run_text}", flush=True)


def run_all(commands: Sequence[Command], cwd: Path, logs: Path, timeout_s: float, first: int = 1) -> list[Result]:
    """Run the commands in order (skips recorded, not run); a failure prints its log's tail and the run goes on."""
    results: list[Result] = []
    for index, command in enumerate(commands, start=first):
        announce(command, "run")
        if command.skip_reason is not None:
            results.append(Result(command, "skipped"))
            continue
        result = run_one(command, cwd, copy_env(cwd), logs / log_name(index, command), timeout_s)
        results.append(result)
        print(f"    {status_text(result)} in {result.wall_s:.1f} s", flush=True)
        if result.status == "interrupted":
            print("interrupted: the summary so far", flush=True)
            break
        if failed(result):
            assert result.log is not None
            why = f" after {timeout_s:g} s" if result.status == "timeout" else ""
            print(f"--- {command.where} {status_text(result)}{why}; last {TAIL_LINES} lines of {result.log}:\n"
                  f"{tail(result.log)}\n---", flush=True)
    return results


def by_doc(commands: Sequence[Command]) -> list[list[Command]]:
    """The commands grouped by doc, docs and commands in their order."""
    groups: dict[str, list[Command]] = {}
    for c in commands:
        groups.setdefault(c.doc, []).append(c)
    return list(groups.values())


def run_docs(commands: Sequence[Command], tmp: Path, timeout_s: float) -> list[Result]:
    """Each doc's commands in a fresh copy of its own: a doc is read from a fresh checkout, and what one doc's
    commands store (a campaign, a study) does not change what another's do."""
    logs = tmp / "logs"
    logs.mkdir()
    results: list[Result] = []
    for number, group in enumerate(by_doc(commands), start=1):
        copy = make_copy(ROOT, tmp / f"{number:02d}")
        check_no_reinstall(copy)
        print(f"{group[0].doc}: {sum(c.skip_reason is None for c in group)} commands in {copy} (logs in {logs})",
              flush=True)
        results += run_all(group, copy, logs, timeout_s, first=len(results) + 1)
        if results and results[-1].status == "interrupted":
            break
    return results


def summary(results: Sequence[Result]) -> str:
    """Every command with its status and wall time, then the counts."""
    lines = ["summary:"]
    for r in results:
        wall = f"{r.wall_s:7.1f} s" if r.status != "skipped" else " " * 9
        extra = f" ({r.command.skip_reason})" if r.status == "skipped" else ""
        lines.append(f"  {status_text(r):<15} {wall}  {r.command.where}: {split_comment(r.command.text)[0]}{extra}")
    ok, skipped = (sum(r.status == s for r in results) for s in ("ok", "skipped"))
    lines.append(f"{ok} ok, {sum(map(failed, results))} failed, {skipped} skipped; "
                 f"{sum(r.wall_s for r in results):.1f} s")
    return "\n".join(lines)


# -- the command line ----------------------------------------------------------------------------

def shown(path: Path) -> str:
    """A doc's name as printed: relative to the repository root when inside it."""
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def default_docs(root: Path) -> list[Path]:
    """README.md, then docs/*.md in name order."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def read_commands(docs: Iterable[Path], knobs: Sequence[Knob]) -> list[Command]:
    """Every command of the docs, in doc order; DocError for a doc that cannot be read."""
    out: list[Command] = []
    for doc in docs:
        try:
            text = doc.read_text(encoding="utf-8")
        except OSError as exc:
            raise DocError(f"{doc}: cannot read: {exc.strerror}") from None
        out.extend(extract(text, shown(doc), knobs))
    return out


def selected(commands: Sequence[Command], patterns: Sequence[str] | None) -> list[Command]:
    """The commands whose `doc:line: text` matches one of the --only regexes (all without any)."""
    if not patterns:
        return list(commands)
    try:
        regexes = [re.compile(p) for p in patterns]
    except re.error as exc:
        raise DocError(f"--only: not a regular expression: {exc}") from None
    return [c for c in commands if any(r.search(f"{c.where}: {c.text}") for r in regexes)]


def parser() -> argparse.ArgumentParser:
    """The runner's command line."""
    p = argparse.ArgumentParser(prog="python -m tests.doccmds", description=__doc__.split("\n\n")[0])
    p.add_argument("docs", nargs="*", type=Path, metavar="DOC", help="docs to run (default: README.md, docs/*.md)")
    p.add_argument("--list", action="store_true", help="only print the commands as they would run, with skips")
    p.add_argument("--only", action="append", metavar="PATTERN",
                   help="run only commands whose `doc:line: command` matches this regex (repeatable)")
    p.add_argument("--knobs", type=Path, default=ROOT / "docs" / "testing.md", metavar="FILE",
                   help="the doc whose knob table shrinks the campaigns (default: docs/testing.md)")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, metavar="S",
                   help=f"wall-time limit per command, seconds (default {DEFAULT_TIMEOUT_S})")
    p.add_argument("--keep", action="store_true", help="keep the copy and the logs (default: removed at the end)")
    return p


def print_list(commands: Sequence[Command]) -> None:
    """--list: each command as it would run, with the variables of its doc when they change."""
    env: tuple[tuple[str, str], ...] | None = None
    for c in commands:
        if c.env != env and c.env:
            print(f"env {c.doc}: " + " ".join(f"{k}={v}" for k, v in c.env))
        env = c.env
        announce(c, "run")


def term_as_interrupt(signum: int, frame: object) -> None:
    """SIGTERM (a CI job cancelled) ends the running command's group and prints the summary, as Ctrl-C does."""
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Read, list or run the docs' commands; 0 all ok, 1 a command failed, 2 bad input."""
    args = parser().parse_args(argv)
    try:
        knobs = load_knobs(args.knobs)
        commands = selected(read_commands(args.docs or default_docs(ROOT), knobs), args.only)
        if args.list:
            print_list(commands)
            return 0
        tmp = Path(tempfile.mkdtemp(prefix="cpsdiff-docs-"))
        try:
            results = run_docs(commands, tmp, args.timeout)
        finally:
            if args.keep:
                print(f"kept {tmp}")
            else:
                shutil.rmtree(tmp, ignore_errors=True)
                print(f"removed {tmp} (--keep keeps the copy and the logs)")
    except DocError as exc:
        print(f"doccmds: error: {exc}", file=sys.stderr)
        return 2
    print(summary(results))
    return 1 if any(map(failed, results)) else 0


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, term_as_interrupt)
    sys.exit(main())
