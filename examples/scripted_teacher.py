"""A person-like teacher for `ilg train MAZE-TASK --teacher browser`, through the JSON API.

    python3 examples/scripted_teacher.py -- ilg train diagonal-maze-3x3 --teacher browser --out DIR

Starts the `ilg` command after `--`, reads the page's address from its first line, and answers
every question as a careful person looking at the maze would: a rollout reached a landmark if
its (x, y) came within the landmark's disk (the first such step is the entry step); an
illustration is points near the disk's centre, at rest. Standard library only.
"""

import json
import math
import subprocess
import sys
import time
import urllib.error
import urllib.request


def main():
    cmd = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    run = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    first = run.stdout.readline().strip()
    if not first.startswith("teacher: open "):
        sys.exit(f"expected the teacher's address, got: {first!r}")
    url = first[len("teacher: open "):]
    base, token = url.split("/?token=")

    def call(path, body=None):
        req = urllib.request.Request(base + path, data=None if body is None else json.dumps(body).encode(),
                                     headers={"Authorization": "Bearer " + token})
        with urllib.request.urlopen(req, timeout=30) as r:
            return json.load(r)

    status = call("/api/status")
    disks = {name: (c, r) for name, c, r in status["plane"]["disks"]}
    asked = {"query": 0, "illustration": 0}
    while run.poll() is None:
        try:
            pending = call("/api/pending")
        except (urllib.error.URLError, ConnectionError):
            break
        if not pending:
            time.sleep(0.01)
            continue
        p = pending[0]
        (cx, cy), r = disks[p["vertex"]]
        asked[p["kind"]] += 1
        if p["kind"] == "illustration":
            obs = [[cx + 0.3 * r * math.cos(2.4 * k), cy + 0.3 * r * math.sin(2.4 * k)] + [0.0] * (status["obs_dim"] - 2)
                   for k in range(p["count"])]
            answer = {"id": p["id"], "observations": obs}
        else:
            entry = next((t for t, o in enumerate(p["observations"]) if math.hypot(o[0] - cx, o[1] - cy) <= r), None)
            answer = {"id": p["id"], "success": entry is not None, "entry_step": entry}
        try:
            call("/api/answer", answer)
        except urllib.error.HTTPError as e:
            sys.exit(f"answer refused: {e.read().decode()}")
    rest = run.stdout.read()
    print(rest, end="")
    print(f"scripted teacher: {asked['query']} queries, {asked['illustration']} illustration requests answered")
    sys.exit(run.wait())


if __name__ == "__main__":
    main()
