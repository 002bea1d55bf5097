"""Wall time of a whole study with 1 and 2 local workers and on a local Ray of 2 CPUs.

    python benchmarks/study_speed.py --study table1 --episodes 10 --out results/table1

Each configuration runs the study from scratch in `OUT/speed/<label>/`; the rows it
produces are checked against the 1-worker run (everything but the timing columns must be
equal). The wall times go to `OUT/speed.json`, and the study's report in `OUT` is written
again with them (its own episodes are the same seeds, so none are run twice).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shutil
import sys
import time
from pathlib import Path

from drake_metaloco import evaluate as evaluation

CONFIGURATIONS = (  # label, executor, CPUs
    ("1 local worker", "local", 1),
    ("2 local workers", "local", 2),
    ("local Ray, 2 CPUs", "ray", 2),
)


def _directory_name(label: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in label).strip("_")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--study", default="table1", help=", ".join(evaluation.STUDIES))
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--duration", type=float, help="shorten every episode (seconds)")
    args = parser.parse_args()
    if args.study not in evaluation.STUDIES:
        print(f"error: unknown study {args.study!r}", file=sys.stderr)
        return 2
    runs = []
    reference = None
    for label, executor, cpus in CONFIGURATIONS:
        out = args.out / "speed" / _directory_name(label)
        shutil.rmtree(out, ignore_errors=True)  # from scratch: nothing skipped
        start = time.perf_counter()
        evaluation.evaluate(
            args.study,
            episodes=args.episodes,
            seed=args.seed,
            out=out,
            workers=cpus,
            executor=executor,
            duration_s=args.duration,
        )
        wall_time = time.perf_counter() - start
        outcomes = evaluation.episode_outcomes(out / "episodes.csv")
        reference = reference or outcomes
        runs.append(
            {
                "label": label,
                "executor": executor,
                "cpus": cpus,
                "wall_time_s": wall_time,
                "episodes": len(outcomes),
                "identical": outcomes == reference,
            }
        )
        print(f"{label:20s} {wall_time / 60:6.1f} min  same rows: {outcomes == reference}")
    base = runs[0]["wall_time_s"]
    for run in runs[1:]:
        print(f"speed-up of {run['label']}: {base / run['wall_time_s']:.2f}×")
    command = (
        f"python benchmarks/study_speed.py --study {args.study} --episodes {args.episodes} "
        f"--seed {args.seed} --out {args.out}"
    )
    speed = {
        "command": command,
        "episodes": runs[0]["episodes"],
        "machine": f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}",
        "date": datetime.date.today().isoformat(),
        "runs": runs,
    }
    (args.out).mkdir(parents=True, exist_ok=True)
    (args.out / evaluation.SPEED_FILE).write_text(json.dumps(speed, indent=2) + "\n")
    if args.duration is None:
        # The study's own report, now with the wall times (its episodes are done already
        # when it was run with the same seeds; any missing ones run here).
        evaluation.evaluate(
            args.study, episodes=args.episodes, seed=args.seed, out=args.out, workers=2
        )
    return 0 if all(run["identical"] for run in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
