"""Wall time of a whole study with 1 and 2 local workers and on a local Ray of 2 CPUs.

    python benchmarks/study_speed.py --study table1 --episodes 10 --out results/table1

Each configuration runs the study from scratch in `OUT/speed/<label>/`, alone on the
machine; the rows it produces are checked against the 1-worker run (everything but the
timing columns must be equal). `--only local1` re-measures one configuration. The wall
times go to `OUT/speed.json`, and the study's report in `OUT` is written again with them
(its own episodes are the same seeds, so none are run twice).
"""

from __future__ import annotations

import csv
import datetime
import json
import os
import platform
import shutil
import sys
import time
from pathlib import Path

from drake_metaloco.programs.cli import ProgramParser
from drake_metaloco.programs.output_paths import output_path, outputs_refused, study_outputs
from drake_metaloco.studies.evaluate import SPEED_FILE, evaluate
from drake_metaloco.studies.registry import STUDIES
from drake_metaloco.studies.runner import SERIES_DIR
from drake_metaloco.studies.table import episode_outcomes

CONFIGURATIONS = {  # name: label, executor, CPUs
    "local1": ("1 local worker", "local", 1),
    "local2": ("2 local workers", "local", 2),
    "ray2": ("local Ray, 2 CPUs", "ray", 2),
}


def _directory_name(label: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in label).strip("_")


def _episode_time(out: Path) -> float:
    """The episodes' own wall times, summed: what one worker would have taken for them at
    the machine's speed during this run (the machine's speed drifts from hour to hour)."""
    with (out / "episodes.csv").open(newline="") as file:
        return sum(float(row["wall_time_s"]) for row in csv.DictReader(file))


def main(argv: list[str] | None = None) -> int:
    parser = ProgramParser(prog="python benchmarks/study_speed.py", description=__doc__)
    parser.add_argument("--study", default="table1", help=", ".join(STUDIES))
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=output_path, required=True)
    parser.add_argument("--duration", type=float, help="shorten every episode (seconds)")
    parser.add_argument(
        "--only",
        nargs="+",
        choices=tuple(CONFIGURATIONS),
        help="re-measure only these configurations; the others keep their speed.json entry",
    )
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="run nothing: rewrite speed.json and the report from the earlier runs",
    )
    parser.add_argument("--remark", help="a line on the conditions, printed in the report")
    args = parser.parse_args(argv)
    if outputs_refused(parser, args, {"--out": study_outputs(args.study)}):
        return 2
    if args.report_only:
        args.only = []
    if args.study not in STUDIES:
        print(f"error: unknown study {args.study!r}", file=sys.stderr)
        return 2
    speed_path = args.out / SPEED_FILE
    previous, remark = {}, args.remark
    if args.only is not None and speed_path.is_file():
        earlier = json.loads(speed_path.read_text())
        previous = {run["label"]: run for run in earlier["runs"]}
        remark = remark or earlier.get("remark")
    runs = []
    reference = None
    for name, (label, executor, cpus) in CONFIGURATIONS.items():
        out = args.out / "speed" / _directory_name(label)
        if args.only is not None and name not in args.only:
            if label not in previous:
                print(f"error: no earlier measurement of {label!r} in {speed_path}")
                return 2
            if (out / "episodes.csv").is_file():
                outcomes = episode_outcomes(out / "episodes.csv")
                reference = reference or outcomes
                check = {"identical": outcomes == reference, "episode_time_s": _episode_time(out)}
            else:  # its rows are gone: keep what was measured when they were there
                check = {}
            runs.append(previous[label] | check)
            print(f"{label:20s} {runs[-1]['wall_time_s'] / 60:6.1f} min  (earlier run)")
            continue
        shutil.rmtree(out, ignore_errors=True)  # from scratch: nothing skipped
        start = time.perf_counter()
        evaluate(
            args.study,
            episodes=args.episodes,
            seed=args.seed,
            out=out,
            workers=cpus,
            executor=executor,
            duration_s=args.duration,
        )
        wall_time = time.perf_counter() - start
        outcomes = episode_outcomes(out / "episodes.csv")
        # The series and plots repeat the study's own; the rows and report are the record.
        shutil.rmtree(out / SERIES_DIR, ignore_errors=True)
        for plot in out.glob("*.png"):
            plot.unlink()
        reference = reference or outcomes
        runs.append(
            {
                "label": label,
                "executor": executor,
                "cpus": cpus,
                "wall_time_s": wall_time,
                "episodes": len(outcomes),
                "episode_time_s": _episode_time(out),
                "identical": outcomes == reference,
            }
        )
        print(f"{label:20s} {wall_time / 60:6.1f} min  same rows: {outcomes == reference}")
    base = runs[0]["wall_time_s"]
    for run in runs:
        parallel = run.get("episode_time_s")
        print(
            f"{run['label']:20s} speed-up {base / run['wall_time_s']:.2f}×, episode time / "
            f"wall time {parallel / run['wall_time_s'] if parallel else float('nan'):.2f}"
        )
    command = (
        f"python benchmarks/study_speed.py --study {args.study} --episodes {args.episodes} "
        f"--seed {args.seed} --out {args.out}"
    )
    for run in runs:
        run.setdefault("date", datetime.date.today().isoformat())
    speed = {
        "command": command,
        "episodes": runs[0]["episodes"],
        "machine": f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}",
        "date": datetime.date.today().isoformat(),
        "runs": runs,
        "remark": remark,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    speed_path.write_text(json.dumps(speed, indent=2) + "\n")
    if args.duration is None:
        # The study's own report, now with the wall times (its episodes are done already
        # when it was run with the same seeds; any missing ones run here).
        evaluate(args.study, episodes=args.episodes, seed=args.seed, out=args.out, workers=2)
    return 0 if all(run["identical"] for run in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
