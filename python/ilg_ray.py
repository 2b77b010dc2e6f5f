"""ilg's Ray backend for `ilg sweep --backend ray` (shipped inside the ilg binary).

Submits one Ray task per run of a sweep directory's plan (num_cpus=1); each task runs
`ilg sweep-one DIR K`, which starts, resumes or skips run K and prints its outcome as one JSON
line. This driver prints each outcome as it arrives, for ilg to show. With --address it joins a
running cluster (`ray start --head` on one machine, `ray start --address=...` on the others);
without, ray.init() starts a local cluster of --num-cpus CPUs and stops it at the end. The
`ilg` executable and DIR must be at the same paths on every node.
"""

import argparse
import json
import subprocess
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ilg", required=True)
    ap.add_argument("--dir", required=True)
    ap.add_argument("--runs", type=int, required=True)
    ap.add_argument("--num-cpus", type=int, default=None)
    ap.add_argument("--address", default=None)
    a = ap.parse_args()
    try:
        import ray
    except ImportError:
        sys.exit("ray is not installed for this Python: run scripts/setup-ray or set ILG_RAY_PYTHON")

    if a.address:
        ray.init(address=a.address, logging_level="ERROR", log_to_driver=False)
    else:
        ray.init(num_cpus=a.num_cpus, include_dashboard=False, logging_level="ERROR",
                 log_to_driver=False)

    @ray.remote(num_cpus=1, max_retries=0)
    def one(k):
        p = subprocess.run([a.ilg, "sweep-one", a.dir, str(k)], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
        for line in reversed(p.stdout.splitlines()):
            if line.startswith("{"):
                return line
        return json.dumps({"index": k, "name": f"run {k}", "status": "failed",
                           "detail": f"worker exit {p.returncode}: {p.stderr.strip()[-400:]}",
                           "wall_s": 0.0})

    pending = [one.remote(k) for k in range(a.runs)]
    index = {ref: k for k, ref in enumerate(pending)}
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            try:
                line = ray.get(ref)
            except Exception as e:  # a task that died (node lost, killed worker)
                line = json.dumps({"index": index[ref], "name": f"run {index[ref]}",
                                   "status": "failed", "detail": f"Ray task failed: {e}",
                                   "wall_s": 0.0})
            print(line, flush=True)
    ray.shutdown()


if __name__ == "__main__":
    main()
