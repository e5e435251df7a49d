"""A fuzzer of the ``toggledyn`` command line: thousands of hostile invocations.

Each case is one command line (bad numbers, units, NaN/inf, negative and huge values,
missing files, folders, unwritable and special paths, hostile names in model and study
files, option combinations) run in its own child process (forked from a parent that has
imported toggledyn, so a case costs milliseconds, not an interpreter start) inside a
fresh sandbox folder, with a per-case timeout.  Every outcome is classified:

* ``clean``      exit status 2 and one line ``toggledyn...: error: ...`` on stderr;
* ``accepted``   exit 0 (or 1 from ``validate``) for a case that may be valid, with sane
                 output (strict JSON for ``--json``; no raw control characters);
* ``traceback``  a Python traceback, or an exit status other than 0/1/2;
* ``hang``       the case did not finish within the timeout;
* ``nonsense``   success for a case that is certainly invalid, invalid JSON, raw control
                 characters on the terminal, a file written outside the sandbox folder or
                 the ``--plot`` folder, a temporary file left behind;
* ``unclean``    exit 2 with a message that is not one line.

Run: ``python benchmarks/fuzz_cli.py [--n 2200] [--jobs 2] [--timeout 30] [--seed 13]
[--show 5]``; it prints a table per kind and exits 1 if any case is a traceback, a hang,
nonsense or unclean.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import os
import random
import re
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

OK_CLASSES = ("clean", "accepted")

# ------------------------------------------------------------------------------ cases


@dataclass
class Case:
    """One invocation: ``argv``; ``kind`` (the mutation class); ``invalid``: True when
    the command line is certainly invalid (success is nonsense), None when it may be
    valid; ``files``: sandbox files to create (name → text, or a marker)."""

    kind: str
    argv: list[str]
    invalid: bool | None = True
    files: dict[str, str] = field(default_factory=dict)
    target: str | None = None  # the option (or argument) a clean error should name


#: values that are never a valid number for any option
NEVER = ["nan", "NaN", "inf", "-inf", "+inf", "Infinity", "abc", "", " ", "1,5", "2 3",
         "1e309", "-1e309", "0x10", "1..2", "--", "1e", "e5", "nan ms", "inf s", "1e999 ms",
         "9" * 400, "1" * 5000, "\x00", "1\x00", "½", "1/0", "(1", "**2", "1 2 3 ms",
         "ms", "s", "deg", "mm", "1 kg", "1 N", "5 parsec/s", "1 m/s", "null", "True",
         "[1]", "{}", "1e-5;rm -rf /", "$(echo 1)", "1e-5\n2"]
#: values that are invalid wherever the option is a positive quantity
NOT_POSITIVE = ["0", "-0", "-1", "-1e-9", "-1e9", "0.0", "-0.0", "-5 ms", "0 s", "-1ms"]
#: values that may be valid for some option (the oracle accepts either outcome)
MAYBE = ["1", "10", "0.5", "1e-3", "1e-5", "1e-9", "1e-12", "1e-13", "1e-14", "1e-20",
         "1e9", "1e300", "1e-300", "0.1", "0.1000001", "2", "3", "100", "360", "-30", "1ms",
         "20 ms", "20ms", "0.02 s", "5 ns", "2 us", "1 min", "30 deg", "0.5 rad", "12 mm",
         "1 turn", "1e-3 s", "+1", "1_000", "١٢", "  7  ", "20 millisecond", "1 fortnight"]

#: options whose valid values make long runs (a breaker closing, an Exudyn comparison):
#: only a few of MAYBE are tried
SLOW = {("close", "--t-end"), ("validate", "--t-end")}
MAYBE_FEW = ["1e-3", "20 ms", "0.5", "1e-9", "2 us"]

RUN = ["run", "fourbar-toggle"]
SHORT = ["--t-end", "2ms"]

#: (command prefix, option, whether its value must be positive, extra args that make a
#: valid remainder short)
NUMERIC = [
    (RUN, "--rtol", True, SHORT),
    (RUN, "--atol", True, SHORT),
    (RUN, "--t-end", True, []),
    ([*RUN, "--method", "rk4"], "--dt", True, SHORT),
    (["run", "slider-crank-toggle", "--method", "rk4"], "--dt", True, SHORT),
    (["close", "vacuum-breaker", "--no-margin", "--method", "rk4", "--friction", "lagged"],
     "--dt", True, []),
    (["run", "toggle-clamp"], "--t-end", True, []),
    (["run", "slider-crank-toggle"], "--rtol", True, SHORT),
    (["torque", "fourbar-toggle", "--n", "5"], "--from", False, []),
    (["torque", "fourbar-toggle", "--n", "5"], "--to", False, []),
    (["torque", "slider-crank-toggle", "--n", "5"], "--from", False, []),
    (["torque", "toggle-clamp", "--n", "5"], "--to", False, []),
    (["torque", "fourbar-toggle"], "--n", True, []),
    (["close", "vacuum-breaker", "--no-margin", "--t-end", "1ms"], "--rtol", True, []),
    (["close", "vacuum-breaker", "--no-margin"], "--t-end", True, []),
    (["close", "vacuum-breaker", "--no-margin", "--t-end", "1ms"], "--margin-tol", True, []),
    (["open", "vacuum-breaker", "--t-end", "1ms"], "--atol", True, []),
    (["study", "STUDY", "--quiet"], "--workers", True, []),
    (["study", "STUDY", "--quiet"], "--limit", False, []),
    (["validate", "fourbar-toggle", "--t-end", "1ms"], "--step", True, []),
    (["validate", "fourbar-toggle", "--step", "1e-4"], "--t-end", True, []),
    (["validate", "fourbar-toggle", "--t-end", "1ms"], "--rtol", True, []),
    (["validate", "fourbar-toggle", "--t-end", "1ms"], "--tol-angle", True, []),
    (["validate", "fourbar-toggle", "--t-end", "1ms"], "--tol-reaction", True, []),
    ([*RUN, "--measured", "CURVE"], "--align-time", False, SHORT),
]

STUDY = """kind = "sweep"
model = "fourbar-toggle"
responses = ["t_final_s"]
[simulation]
friction = "off"
t_end = "2 ms"
[[variables]]
path = "springs.drive.stiffness"
lower = 400
upper = 600
n = 2
"""
CURVE = "t [ms],rocker angle [deg]\n0,119\n1,118.9\n2,118.5\n"

HOSTILE_NAMES = ["../../escaped", "../../../../../escaped", "/tmp/abs-escape", "$x$ and $",
                 "$\\frac{1}{0}$", "bell\\u0007", "clear\\u001b[2J\\u001b[H", "rtl\\u202eevil",
                 "n" * 200_000, "..", ".", "", " ", "a/b\\\\c", "CON", "x\\ty", "ümlaut ✓", "$$",
                 "{}%s%n"]


def _model_with_name(name: str) -> str:
    from toggledyn.examples import example_path

    text = example_path("fourbar-toggle").read_text(encoding="utf-8")
    return text.replace('name = "fourbar-toggle"', f'name = "{name}"', 1)


def _study_with_name(name: str) -> str:
    return f'name = "{name}"\n' + STUDY


def cases(n: int, seed: int) -> list[Case]:
    """At least ``n`` cases (all systematic ones, topped up with random combinations)."""
    rng = random.Random(seed)
    out: list[Case] = []
    # 1. numbers: every numeric option with never-valid, not-positive and maybe values
    for prefix, option, positive, short in NUMERIC:
        for v in NEVER:
            out.append(Case("bad number", [*prefix, option, v, *short], True, target=option))
        for v in NOT_POSITIVE:
            out.append(Case("not positive", [*prefix, option, v, *short],
                            True if positive else None, target=option))
        slow = (prefix[0], option) in SLOW
        for v in (MAYBE_FEW if slow else MAYBE):
            out.append(Case("maybe valid", [*prefix, option, v, *short], None, target=option))
    # 2. units given as a separate word, and wrong units
    for prefix, option, _, short in NUMERIC:
        for v, unit in (("20", "ms"), ("2", "kg"), ("1", "parsec"), ("-3", "ms"),
                        ("nan", "s"), ("30", "deg"), ("5", "mm")):
            out.append(Case("units", [*prefix, option, v, unit, *short], None))
    # 3. files: missing, folders, unwritable, special, in the wrong place
    paths_in = ["missing.toml", "DIR", "/proc/self/nope.toml", "FIFO", "EMPTY", "BINARY",
                "/", "x" * 5000, "CURVE_BAD", "BINARY.csv"]
    paths_out = ["DIR", "/proc/nope/out.png", "/proc/self/status", "FIFO", "FILE/sub.png",
                 "out.txt", "out.", "", " ", "x" * 300 + ".png", "new/deep/out.png",
                 "/sys/nope.png", "READONLY"]
    for p in paths_in:
        named = p[:40]  # a clean error echoes the path (or its start)
        out.append(Case("input path", ["run", p, *SHORT], True, target=named))
        out.append(Case("input path", [*RUN, "--measured", p, *SHORT], True, target=named))
        out.append(Case("input path", ["study", p], True, target=named))
        out.append(Case("input path", ["torque", p], True, target=named))
        out.append(Case("input path", ["close", p], True, target=named))
        out.append(Case("input path", ["validate", p], True, target=named))
    # what each output takes: a plot file, a data file, or a folder
    always_bad = {"/proc/nope/out.png", "/proc/self/status", "FIFO", "FILE/sub.png", "", " ",
                  "/sys/nope.png"}
    bad_for = {"plot file": always_bad | {"DIR", "out.txt"}, "data file": always_bad | {"DIR"},
               "folder": always_bad | {"FILE/sub.png", "READONLY"}}
    close = ["close", "vacuum-breaker", "--no-margin", "--t-end", "1ms"]
    study = ["study", "STUDY", "--quiet"]
    for p in paths_out:
        for pre, opt_, what in ((RUN, "--csv", "data file"), (RUN, "--plot", "plot file"),
                                (["torque", "fourbar-toggle", "--n", "3"], "--plot",
                                 "plot file"),
                                ([*RUN, "--measured", "CURVE"], "--measured-plot",
                                 "plot file"),
                                (close, "--plot", "folder"), (close, "--csv", "data file"),
                                (study, "--plot", "folder"), (study, "--store", "data file"),
                                (["validate", "fourbar-toggle", "--t-end", "1ms"], "--plot",
                                 "plot file")):
            extra = SHORT if pre[0] == "run" else []
            out.append(Case("output path", [*pre, opt_, p, *extra],
                            True if p in bad_for[what] else None, target=opt_))
    # 4. hostile names in model and study files
    for name in HOSTILE_NAMES:
        out.append(Case("hostile name", ["run", "MODEL", *SHORT], None,
                        {"MODEL": _model_with_name(name)}))
        out.append(Case("hostile name", ["run", "MODEL", *SHORT, "--json"], None,
                        {"MODEL": _model_with_name(name)}))
        out.append(Case("hostile name", ["run", "MODEL", *SHORT, "--plot", "plots/m.png"],
                        None, {"MODEL": _model_with_name(name)}))
        out.append(Case("hostile name", ["study", "STUDY", "--quiet", "--workers", "1",
                                         "--plot", "plots"], None,
                        {"STUDY": _study_with_name(name)}))
        out.append(Case("hostile name", ["torque", "MODEL", "--n", "3"], None,
                        {"MODEL": _model_with_name(name)}))
    # 5. option combinations and argument structure
    combos = [
        [*RUN, "--dt", "1ms"], [*RUN, "--method", "rk4", "--rtol", "1e-6"],
        [*RUN, "--friction", "lagged"], [*RUN, "--align-time", "3"],
        [*RUN, "--measured-plot", "m.png"], [*RUN, "--measured-channel", "x"],
        [*RUN, "--measured", "CURVE", "--measured-channel", "no.such.channel", *SHORT],
        [*RUN, "--measured", "CURVE", "--align", "no-such-event", *SHORT],
        ["run", "vacuum-breaker", "--method", "rk4", "--engine", "exact"],
        ["run", "vacuum-breaker", "--method", "rk4", "--engine", "coupled"],
        ["run", "vacuum-breaker", "--friction", "lagged"],
        ["run", "vacuum-breaker", "--method", "rk4", "--dt", "2ms"],
        ["close", "vacuum-breaker", "--friction", "lagged"],
        ["close", "vacuum-breaker", "--method", "rk4", "--rtol", "1e-6"],
        ["close", "vacuum-breaker", "--method", "rk4", "--dt", "1ns"],
        ["close", "vacuum-breaker", "--method", "rk4", "--trip-at", "5ms"],
        ["close", "vacuum-breaker", "--dt", "10us"],
        ["sequence", "vacuum-breaker", "O-C", "--friction", "lagged"],
        [*RUN, "--operation", "nope"], [*RUN, "-o", ""], [*RUN, "--operation", "x" * 10000],
        [*RUN, "--method", "euler"], [*RUN, "--friction", "on"],
        [*RUN, "--t-end", "1ms", "--t-end", "nan"], [*RUN, "--bogus"], ["run"], [],
        ["nope"], ["run", "--", "-x"],
        ["torque", "fourbar-toggle", "--from", "120", "--to", "120"],
        ["torque", "fourbar-toggle", "--from", "10 mm"],
        ["torque", "vacuum-breaker"], ["torque", "fourbar-toggle", "--friction", "lagged"],
        ["close", "fourbar-toggle"], ["open", "toggle-clamp"],
        ["sequence", "vacuum-breaker", "X-Y"], ["sequence", "vacuum-breaker", ""],
        ["sequence", "vacuum-breaker", "O-C", "--plot", "p"],
        ["sequence", "vacuum-breaker", "O" * 1000],
        ["sequence", "fourbar-toggle", "O-C"],
        ["close", "vacuum-breaker", "--align-time", "3"],
        ["close", "vacuum-breaker", "--align", "bounce"],
        ["study", "STUDY", "--scheduler", "not an address"],
        ["study", "STUDY", "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],

        ["study", "STUDY_BAD"], ["study", "CURVE"],
        ["validate", "vacuum-breaker", "--t-end", "1ms"],
        ["validate", "fourbar-toggle", "--operation", "nope"],
        ["examples", "--json", "extra"],
    ]
    for c in combos:
        out.append(Case("combination", c, True))
    # control cases that must succeed
    for c in (["examples"], ["examples", "--json"], ["--help"], ["run", "--help"],
              [*RUN, *SHORT], [*RUN, *SHORT, "--json"], [*RUN, "--t-end", "2", "ms"],
              ["torque", "fourbar-toggle", "--n", "3", "--json"],
              ["run", "vacuum-breaker", "--method", "rk4", "--friction", "lagged", "--t-end",
               "2ms", "--json"]):
        out.append(Case("valid control", c, False))
    # 6. random combinations of options to reach n
    pool = NEVER + NOT_POSITIVE + MAYBE
    while len(out) < n:
        prefix, option, positive, short = rng.choice(NUMERIC)
        argv = [*prefix, option, rng.choice(pool)]
        k = rng.randint(0, 2)
        for _ in range(k):
            _, o2, _, _ = rng.choice([x for x in NUMERIC if x[0][0] == prefix[0]])
            argv += [o2, rng.choice(pool)]
        invalid = None
        vals = argv[len(prefix):]
        for o, v in zip(vals[::2], vals[1::2], strict=False):
            pos = next(x[2] for x in NUMERIC if x[1] == o)
            if v in NEVER or (pos and v in NOT_POSITIVE):
                invalid = True
        out.append(Case("random combination", [*argv, *short], invalid))
    return out


# ----------------------------------------------------------------------------- running
def _prepare_sandbox(d: Path, case: Case) -> list[str]:
    """Create the files a case refers to and return its argv with them substituted."""
    d.mkdir(parents=True)
    (d / "STUDY").write_text(STUDY, encoding="utf-8")
    (d / "STUDY_BAD").write_text("kind = [1, 2\n", encoding="utf-8")
    (d / "CURVE").write_text(CURVE, encoding="utf-8")
    (d / "CURVE_BAD").write_text("t [ms],x [mm]\n0,nan\n1,inf\n", encoding="utf-8")
    (d / "EMPTY").write_text("", encoding="utf-8")
    (d / "BINARY").write_bytes(b"\xff\xfe\x00name = \xc3\x28 \x80\x81" * 50)
    (d / "BINARY.csv").write_bytes(b"\xff\xfe\x00t,x\n\x80\x81" * 50)
    (d / "DIR").mkdir()
    (d / "DIR" / "inner.toml").write_text("x = 1\n", encoding="utf-8")
    (d / "FILE").write_text("a file\n", encoding="utf-8")
    (d / "READONLY").write_text("read-only\n", encoding="utf-8")
    os.chmod(d / "READONLY", 0o444)
    os.mkfifo(d / "FIFO")
    for name, text in case.files.items():
        (d / name).write_text(text, encoding="utf-8")
    return list(case.argv)


def _child(argv: list[str], d: Path, out: Path, err: Path) -> None:  # pragma: no cover
    """In the forked child: run the CLI in ``d`` with stdout/stderr to files."""
    os.chdir(d)
    fo = os.open(out, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    fe = os.open(err, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fo, 1)
    os.dup2(fe, 2)
    os.setsid()
    code = 1
    try:
        from toggledyn.cli import main

        sys.argv = ["toggledyn", *argv]
        code = main(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code if isinstance(code, int) else 1)


_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f\x9b]")


def classify(case: Case, code: int | None, out: str, err: str, strays: list[str],
             temps: list[str]) -> tuple[str, str]:
    """The class of one outcome and a short reason."""
    if code is None:
        return "hang", "timed out"
    if "Traceback (most recent call last)" in err:
        last = [ln for ln in err.strip().splitlines() if ln.strip()][-1:]
        return "traceback", last[0][:160] if last else "traceback"
    if strays:
        return "nonsense", f"wrote outside its folder: {strays[:3]}"
    if temps:
        return "nonsense", f"left temporary files: {temps[:3]}"
    if _CONTROL.search(out) or _CONTROL.search(err):
        return "nonsense", "raw control characters on the terminal"
    if code == 2:
        lines = [ln for ln in err.strip().splitlines() if ln.strip()]
        if len(lines) == 1 and lines[0].startswith("toggledyn") and "error:" in lines[0] \
                and len(lines[0]) < 1000:
            return "clean", lines[0]
        return "unclean", (err.strip()[:160] or "exit 2 without a message")
    if code in (0, 1) and not (code == 1 and case.argv[:1] != ["validate"]):
        if case.invalid:
            return "nonsense", f"exit {code} for an invalid command line"
        if "--json" in case.argv and code == 0 and "--help" not in case.argv:
            try:
                json.loads(out, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
            except ValueError as exc:
                return "nonsense", f"invalid JSON: {str(exc)[:80]}"
        if case.invalid is False and code != 0:
            return "nonsense", f"a valid control case exited {code}"
        return "accepted", out.strip().splitlines()[0][:100] if out.strip() else ""
    return "traceback", f"exit status {code}: {err.strip()[-160:]}"


def _scan(d: Path, base: Path, root: Path) -> tuple[list[str], list[str]]:
    """Files a case wrote outside its work folder (in its case folder, in the fuzzer's
    base folder outside the cases, or in /tmp under an escaping name), and hidden
    (temporary) files left in its work folder."""
    work = d / "work"
    strays = [str(p) for p in d.rglob("*") if p.is_file() and work not in p.parents
              and p.name not in ("stdout", "stderr")]
    strays += [str(p) for p in base.rglob("*") if p.is_file() and root not in p.parents]
    strays += [str(p) for p in Path("/tmp").glob("escaped*")]
    strays += [str(p) for p in Path("/tmp").glob("abs-escape*")]
    temps = [str(p.relative_to(work)) for p in work.rglob(".*") if p.is_file()]
    return strays, temps


def run_all(all_cases: list[Case], jobs: int, timeout: float, root: Path
            ) -> list[tuple[Case, str, str, float]]:
    """Run the cases, ``jobs`` at a time; returns (case, class, reason, seconds)."""
    results: list[tuple[Case, str, str, float]] = []
    running: dict[int, tuple[Case, Path, float]] = {}
    todo = list(enumerate(all_cases))
    while todo or running:
        while todo and len(running) < jobs:
            i, case = todo.pop(0)
            d = root / f"case{i:05d}"
            argv = _prepare_sandbox(d / "work", case)
            pid = os.fork()
            if pid == 0:  # pragma: no cover - child
                _child(argv, d / "work", d / "stdout", d / "stderr")
            running[pid] = (case, d, time.monotonic())
        time.sleep(0.002)
        for pid, (case, d, t0) in list(running.items()):
            done, status = os.waitpid(pid, os.WNOHANG)
            elapsed = time.monotonic() - t0
            code: int | None
            if done == 0:
                if elapsed < timeout:
                    continue
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                code = None
            else:
                code = os.waitstatus_to_exitcode(status)
            del running[pid]
            out = (d / "stdout").read_text(encoding="utf-8", errors="replace")
            err = (d / "stderr").read_text(encoding="utf-8", errors="replace")
            strays, temps = _scan(d, root.parent, root)
            cls, why = classify(case, code, out, err, strays, temps)
            results.append((case, cls, why, elapsed))
            for s in strays:  # do not count one stray file for every later case
                with contextlib.suppress(OSError):
                    Path(s).unlink()
            shutil.rmtree(d, ignore_errors=True)
            done_n = len(results)
            if done_n % 100 == 0:
                print(f"  {done_n}/{len(all_cases)} cases", file=sys.stderr, flush=True)
    return results


def _warm() -> None:
    """Import what the cases use in the parent, so that children fork it ready."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot

    import toggledyn
    import toggledyn.cli
    import toggledyn.dynamics.coupled
    import toggledyn.dynamics.inverse
    import toggledyn.report.plots
    from toggledyn.model.units import registry

    registry()
    toggledyn.simulate(toggledyn.load_model("fourbar-toggle"), t_end=1e-4)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2200, help="least number of cases")
    ap.add_argument("--jobs", type=int, default=2, help="cases run at once")
    ap.add_argument("--timeout", type=float, default=120.0, help="per-case timeout, s")
    ap.add_argument("--seed", type=int, default=13)
    ap.add_argument("--show", type=int, default=5, help="examples shown per bad class")
    ap.add_argument("--only", default=None, help="run only the cases of this kind")
    a = ap.parse_args(argv)
    all_cases = cases(a.n, a.seed)
    if a.only:
        all_cases = [c for c in all_cases if c.kind == a.only]
    _warm()
    base = Path(tempfile.mkdtemp(prefix="fuzz-cli-"))
    root = base / "cases"
    root.mkdir()
    t0 = time.monotonic()
    try:
        results = run_all(all_cases, a.jobs, a.timeout, root)
    finally:
        shutil.rmtree(base, ignore_errors=True)
    wall = time.monotonic() - t0
    classes = ("clean", "accepted", "traceback", "hang", "nonsense", "unclean")
    table: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    for case, cls, _, _ in results:
        table[case.kind][cls] += 1
        table["all"][cls] += 1
    named: dict[str, list[int]] = collections.defaultdict(lambda: [0, 0])
    unnamed = []
    for case, cls, why, _ in results:
        if cls == "clean" and case.target is not None:
            hit = case.target in why or case.target.strip() == ""
            for k in (case.kind, "all"):
                named[k][0] += hit
                named[k][1] += 1
            if not hit:
                unnamed.append((case, why))
    w = max(len(k) for k in table)
    print(f"{'kind':<{w}} " + " ".join(f"{c:>9}" for c in classes) + "      n  names it")
    for kind in [*sorted(k for k in table if k != "all"), "all"]:
        row = table[kind]
        hit, tot = named.get(kind, (0, 0))
        share = f"{100 * hit / tot:7.1f} %" if tot else "        –"
        print(f"{kind:<{w}} " + " ".join(f"{row[c]:>9}" for c in classes)
              + f" {sum(row.values()):>6} {share}")
    print("names it: share of the clean errors of cases with one target option or path "
          "whose message names that option (or echoes the path)")
    for case, why in unnamed[:a.show]:
        print(f"  not named: toggledyn {' '.join(case.argv)[:100]}\n      -> {why[:200]}")
    slow = max(results, key=lambda r: r[3])
    print(f"{len(results)} invocations in {wall:.0f} s; slowest {slow[3]:.1f} s: "
          f"{' '.join(slow[0].argv)[:100]}")
    bad = [r for r in results if r[1] not in OK_CLASSES]
    by_cls: dict[str, list[tuple[Case, str, str, float]]] = collections.defaultdict(list)
    for r in bad:
        by_cls[r[1]].append(r)
    for cls, rs in by_cls.items():
        print(f"\n{cls}: {len(rs)}")
        for case, _, why, _ in rs[:a.show]:
            shown = " ".join(repr(x) if " " in x or not x else x for x in case.argv)
            print(f"  toggledyn {shown[:160]}\n      -> {why}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
