"""``python -m zenform.runtime.studies.point_main``: run the sweep point given as JSON on
stdin (a ``PointTask``) and print its row as one JSON line; the child of ``run_in_child``.
It dies with its parent (SIGTERM, which a distributed run turns into a clean stop)."""

from __future__ import annotations

import json
import sys

from zenform.runtime.launch.spawn import die_with_parent
from zenform.runtime.studies.point import run_task, task_from_json


def main() -> int:
    die_with_parent()
    row = run_task(task_from_json(sys.stdin.read()))
    sys.stdout.write("\n" + json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
