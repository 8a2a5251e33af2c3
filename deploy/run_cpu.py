"""CPU seconds of every process of a dtsil run, sampled from /proc once a second until the
supervisor exits; written as JSON {role: seconds} (a restarted member's starts add up).

    python3 deploy/run_cpu.py RUN_ID SUPERVISOR_PID OUT.json

A member's last sample is at most a second before it exits.
"""

import json
import os
import sys
import time

ROLES = {
    "dtsil-buffer": "buffer",
    "dtsil-learner": "learner",
    "dtsil-run": "supervisor",
    "dtsil-bridge": "bridge",
}


def role(args):
    name = os.path.basename(args[0])
    if name == "dtsil-actor":
        return "actor-" + args[args.index("--actor-id") + 1]
    return ROLES.get(name)


def main():
    run, supervisor, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    tick = os.sysconf("SC_CLK_TCK")
    cpu = {}
    while True:
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                args = open(f"/proc/{pid}/cmdline", "rb").read().decode().split("\0")
                if "--run" not in args or args[args.index("--run") + 1] != run:
                    continue
                # utime and stime, the 14th and 15th fields, after the command in parentheses.
                fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
                name = role(args)
            except (OSError, IndexError, ValueError):
                continue
            if name:
                cpu.setdefault(name, {})[pid] = (int(fields[11]) + int(fields[12])) / tick
        try:
            os.kill(supervisor, 0)
        except OSError:
            break
        time.sleep(1)
    with open(out, "w") as f:
        json.dump({k: sum(v.values()) for k, v in cpu.items()}, f)


if __name__ == "__main__":
    main()
