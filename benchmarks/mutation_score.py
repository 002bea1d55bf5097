"""The mutation score of the modules mutmut is configured for, from its last run.

    mutmut run --max-children 2                  # all of them (pyproject's [tool.mutmut])
    mutmut run "drake_metaloco.episode*"         # or one module's mutants
    python benchmarks/mutation_score.py [--survivors] [--mutants mutants] [--out DIR]

Reads mutmut's results (`mutants/**/*.py.meta`) and prints a table per module group of
the issue (blocks/controllers, blocks/perturbations, learning/planning,
learning/meta/adaptation.py, episode.py) and per file: mutants, killed (the suite
failed, timed out or crashed), survived, with no test reaching them, not yet run, the
score (killed over those run) and the seconds the tests of its mutants took.
`--survivors` lists each survivor's name (`mutmut show NAME` gives its diff); `--out`
writes the table to DIR/report.md (results/mutation_testing, which docs/mutation-testing.md
includes) and each survivor's name to DIR/survivors.md, with the commit it was measured on.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

from drake_metaloco.programs.artifacts import atomic_write_text
from drake_metaloco.programs.cli import ProgramParser
from drake_metaloco.programs.output_paths import output_path, outputs_refused

#: The module groups, as prefixes of a mutated file's path below the mutants folder.
GROUPS = (
    "drake_metaloco/blocks/controllers/",
    "drake_metaloco/blocks/perturbations/",
    "drake_metaloco/learning/planning/",
    "drake_metaloco/learning/meta/adaptation.py",
    "drake_metaloco/episode.py",
)

#: The report's folder: the one shipped folder this benchmark writes.
REPORT_FOLDER = "results/mutation_testing"
#: mutmut's exit codes of a mutant's tests: 0 survived, 33 no tests, None not run yet;
#: anything else (1 failed, 36 or -24 timeout, -11 crashed) killed it.
SURVIVED, NO_TESTS = 0, 33


def outcome(exit_code: int | None) -> str:
    """What a mutant's test run says of it."""
    if exit_code is None:
        return "not run"
    if exit_code == SURVIVED:
        return "survived"
    if exit_code == NO_TESTS:
        return "no tests"
    return "killed"


def file_results(mutants: Path) -> dict[str, dict]:
    """Per mutated file (its path below `mutants`): outcome counts, seconds, survivors."""
    results = {}
    for meta in sorted(mutants.glob("drake_metaloco/**/*.py.meta")):
        data = json.loads(meta.read_text())
        codes = data.get("exit_code_by_key", {})
        if not codes:
            continue
        counts = Counter(outcome(code) for code in codes.values())
        results[str(meta.relative_to(mutants))[: -len(".meta")]] = {
            "counts": counts,
            "seconds": sum((data.get("durations_by_key") or {}).values()),
            "survivors": sorted(key for key, code in codes.items() if code in (0, 33)),
        }
    return results


def row(name: str, counts: Counter, seconds: float) -> str:
    run = sum(counts.values()) - counts["not run"]
    score = f"{100 * counts['killed'] / run:.1f} %" if run else "-"
    return (
        f"| {name} | {sum(counts.values())} | {counts['killed']} | {counts['survived']} | "
        f"{counts['no tests']} | {counts['not run']} | {score} | {seconds:.0f} |"
    )


def table(results: dict[str, dict]) -> list[str]:
    """The markdown table: a row per module group, then one per file of a group of several."""
    lines = [
        "| module | mutants | killed | survived | no tests | not run | score | test s |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for group in GROUPS:
        files = {path: result for path, result in results.items() if path.startswith(group)}
        total = sum((result["counts"] for result in files.values()), Counter())
        seconds = sum(result["seconds"] for result in files.values())
        lines.append(row(f"**{group.removeprefix('drake_metaloco/')}**", total, seconds))
        if len(files) > 1:
            for path, result in files.items():
                name = path.removeprefix(group)
                lines.append(row(f"&nbsp;&nbsp;{name}", result["counts"], result["seconds"]))
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = ProgramParser(
        prog="python benchmarks/mutation_score.py", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--mutants", type=Path, default=Path("mutants"), help="mutmut's folder")
    parser.add_argument("--survivors", action="store_true", help="list the survivors")
    parser.add_argument("--out", type=output_path, default=None, help="write DIR/report.md")
    args = parser.parse_args(argv)
    if outputs_refused(parser, args, {"--out": [REPORT_FOLDER]}):
        return 2
    results = file_results(args.mutants)
    if not results:
        print(f"no mutmut results in {args.mutants}: run `mutmut run` first", file=sys.stderr)
        return 2
    lines = table(results)
    print("\n".join(lines))
    if args.survivors:
        for path, result in results.items():
            for name in result["survivors"]:
                print(f"{path}: {name}")
    if args.out is not None:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True
        ).stdout.strip()
        header = [
            "# Mutation score (mutmut)",
            "",
            "`mutmut run --max-children 2`, then `python benchmarks/mutation_score.py --out "
            f"results/mutation_testing`, on commit `{commit or 'unknown'}`. Killed: the suite "
            "failed, timed out or crashed on the mutant; the score is killed over the mutants "
            "run; test s: the seconds their tests took.",
            "",
        ]
        atomic_write_text(args.out / "report.md", "\n".join(header + lines) + "\n")
        survivors = [f"# Survivors on commit `{commit or 'unknown'}` (`mutmut show NAME`)", ""]
        for path, result in results.items():
            if result["survivors"]:
                survivors += ["", f"## {path}", ""]
                survivors += [f"- `{name}`" for name in result["survivors"]]
        atomic_write_text(args.out / "survivors.md", "\n".join(survivors) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
