#!/usr/bin/env bash
# One run across hosts: the hub (buffer service, learner, its own actors) and actor hosts,
# connected over zenoh (see docs/usage.md, "Many hosts"). Reads a hosts file and prints the
# command for each host, or with --start runs each over ssh (the hub's last).
#   deploy/cluster.sh HOSTS.toml [--start] [-- EXTRA dtsil-run OPTIONS ...]
#
# HOSTS.toml:
#   run = "kdt-cluster"                  # the run id, the same on every host
#   config = "configs/key_door_treasure.toml"
#   port = 7447                          # optional
#   [hub]
#   address = "hub.example"              # how the actor hosts reach the hub
#   name = "hub"                         # optional: its name in the per-host figures
#   actors = 1
#   ssh = "me@hub.example"               # optional: for --start
#   dir = "/home/me/dtsil-rs"            # optional: the checkout there [default: this one]
#   [[hosts]]
#   name = "a"                           # its run id's suffix and per-host figures' name
#   actors = 2
#   ssh = "me@a.example"                 # (and dir) as for the hub
#
# Actor ids are handed out in file order: the hub's first, then each host's.
set -euo pipefail
cd "$(dirname "$0")/.."
if [[ $# -lt 1 || "$1" == -h || "$1" == --help ]]; then
    sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'
    exit 0
fi
hosts_file="$1"
shift
start=0
if [[ "${1:-}" == --start ]]; then
    start=1
    shift
fi
[[ "${1:-}" == -- ]] && shift
[[ -f "$hosts_file" ]] || { echo "error: hosts file $hosts_file does not exist" >&2; exit 1; }
# One line per host: ssh target (or -), checkout dir, then the deploy/local.sh arguments.
plan="$(python3 - "$hosts_file" "$PWD" "$@" <<'PY'
import shlex, sys, tomllib
path, here, extra = sys.argv[1], sys.argv[2], sys.argv[3:]
def fail(why):
    sys.exit(f"error: {path}: {why}")
try:
    with open(path, "rb") as f:
        spec = tomllib.load(f)
except tomllib.TOMLDecodeError as e:
    fail(f"not valid TOML ({e})")
for key in ("run", "config", "hub"):
    if key not in spec:
        fail(f"missing '{key}' (see deploy/cluster.sh --help)")
hub, hosts = spec["hub"], spec.get("hosts", [])
if "address" not in hub:
    fail("[hub] has no 'address'")
port = int(spec.get("port", 7447))
counts = [int(hub.get("actors", 0))] + [int(h.get("actors", 0)) for h in hosts]
if any(c < 0 for c in counts) or sum(counts) == 0:
    fail("the hosts' actors must be at least 0, and some host must have one")
total = sum(counts)
common = ["--config", spec["config"], "--actors", str(total)] + extra
lines = []
first = counts[0]
for h, n in zip(hosts, counts[1:]):
    name = h.get("name", f"host{len(lines)}")
    args = ["--join", f"tcp/{hub['address']}:{port}", "--hub-run", spec["run"],
            "--run", f"{spec['run']}-{name}", "--run-dir", f"runs/{spec['run']}-{name}",
            "--first-actor", str(first), "--host-actors", str(n), "--host-name", name] + common
    lines.append((h.get("ssh", "-"), h.get("dir", here), args))
    first += n
hub_args = ["--hub", "--listen", f"tcp/0.0.0.0:{port}", "--run", spec["run"],
            "--run-dir", f"runs/{spec['run']}", "--host-actors", str(counts[0]),
            "--host-name", hub.get("name", "hub")] + common
lines.append((hub.get("ssh", "-"), hub.get("dir", here), hub_args))
for ssh, d, args in lines:
    print(ssh, shlex.quote(d), " ".join(shlex.quote(a) for a in args))
PY
)"
while read -r ssh dir args; do
    command="cd $dir && deploy/local.sh $args"
    if [[ $start == 0 ]]; then
        echo "${ssh/#-/this host}: $command"
    elif [[ "$ssh" == - ]]; then
        bash -c "$command" &
    else
        ssh "$ssh" "$command" &
    fi
done <<< "$plan"
[[ $start == 1 ]] && wait
exit 0
