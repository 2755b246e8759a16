#!/usr/bin/env bash
# The Slurm path for real, on one machine: install Debian's Slurm and munge (if missing),
# start munged, slurmctld and slurmd on loopback (no systemd), submit SWEEP (default
# sweeps/default.toml) as a 4-task array and its merge with scripts/slurm/submit.sh, wait,
# and compare the merged CSV byte for byte with one run of the whole sweep. Stops every
# daemon it started, by its PID. Needs root (packages, munge user) and a built binary:
# $VIBROSWEEP_BIN, else target/release/vibrosweep (built if missing).
# Tested on Debian 12 (Slurm 22.05, munge 0.5.15). Everything goes under $BASE.
set -euo pipefail
cd "$(dirname "$0")/../.."
SWEEP=${1:-sweeps/default.toml}
TASKS=4
BASE=$(mktemp -d /tmp/vibrosweep-slurm.XXXXXX)
BIN=${VIBROSWEEP_BIN:-$PWD/target/release/vibrosweep}
HOST=$(hostname -s)
export SLURM_CONF=$BASE/etc/slurm.conf
SOCK=$BASE/munge/run/munge.socket.2
say() { echo "slurm test: $*"; }

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    apt-cache policy slurmd 2>/dev/null | grep -q 'Candidate: [0-9]' || apt-get update -qq
    # Without systemd the packages' postinst would start daemons through invoke-rc.d.
    own_policy=
    if [[ ! -e /usr/sbin/policy-rc.d ]]; then
        printf '#!/bin/sh\nexit 101\n' > /usr/sbin/policy-rc.d && chmod 755 /usr/sbin/policy-rc.d
        own_policy=yes
    fi
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        slurmctld slurmd slurm-client munge >/dev/null
    [[ -z $own_policy ]] || rm -f /usr/sbin/policy-rc.d
fi
[[ -x $BIN ]] || cargo build --release

pids=()
stop() {
    local p i
    for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
        p=${pids[i]}
        kill -TERM "$p" 2>/dev/null || continue
        for _ in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.2; done
        kill -KILL "$p" 2>/dev/null || true
    done
}
trap stop EXIT
wait_for() { # SECONDS CMD...: poll every 0.2 s
    local n=$(($1 * 5)); shift
    while ((n-- > 0)); do "$@" >/dev/null 2>&1 && return 0; sleep 0.2; done
    return 1
}

chmod 0755 "$BASE"   # mktemp makes it 0700: munged must reach its socket under it
mkdir -p "$BASE"/{etc,state,spool,log,out} "$BASE"/munge/{etc,run,log,lib}
chown -R munge:munge "$BASE/munge"
chmod 0755 "$BASE/munge" "$BASE/munge/run"   # munged: the socket's folders executable by all
chmod 0700 "$BASE/munge/etc" "$BASE/munge/log" "$BASE/munge/lib"
mungekey --create --keyfile="$BASE/munge/etc/munge.key"
chown munge:munge "$BASE/munge/etc/munge.key" && chmod 0400 "$BASE/munge/etc/munge.key"
setpriv --reuid=munge --regid=munge --init-groups munged -F --socket="$SOCK" \
    --key-file="$BASE/munge/etc/munge.key" --log-file="$BASE/munge/log/munged.log" \
    --pid-file="$BASE/munge/run/munged.pid" --seed-file="$BASE/munge/lib/munged.seed" \
    </dev/null >"$BASE/log/munged.out" 2>&1 &
pids+=($!)
wait_for 10 bash -c "munge -n -S '$SOCK' | unmunge -S '$SOCK'" || { say "munged did not start"; exit 1; }

cat > "$SLURM_CONF" <<CONF
ClusterName=vibrosweep
SlurmctldHost=$HOST(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SOCK
SlurmctldPort=6817
SlurmdPort=6818
StateSaveLocation=$BASE/state
SlurmdSpoolDir=$BASE/spool
SlurmctldPidFile=$BASE/slurmctld.pid
SlurmdPidFile=$BASE/slurmd.pid
SlurmctldLogFile=$BASE/log/slurmctld.log
SlurmdLogFile=$BASE/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
MailProg=/bin/true
SchedulerType=sched/backfill
SchedulerParameters=batch_sched_delay=0,sched_min_interval=0
ReturnToService=2
$(slurmd -C | head -n1) NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=debug Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF
slurmctld -D -i -f "$SLURM_CONF" </dev/null >"$BASE/log/slurmctld.out" 2>&1 &
pids+=($!)
wait_for 20 bash -c "scontrol ping | grep -q 'is UP'" || { say "slurmctld not up"; exit 1; }
slurmd -D -f "$SLURM_CONF" </dev/null >"$BASE/log/slurmd.out" 2>&1 &
pids+=($!)
wait_for 30 bash -c "[[ \$(sinfo -h -N -n $HOST -o %t) == idle ]]" || { say "node not idle"; exit 1; }
say "one-node Slurm up on 127.0.0.1 ($BASE)"

t0=$(date +%s)
read -r array merge < <(VIBROSWEEP=$BIN scripts/slurm/submit.sh "$SWEEP" "$TASKS" \
    "$BASE/out/merged.csv" --backend cpu --threads 1)
say "array job $array ($TASKS tasks), merge job $merge"
wait_for 600 bash -c "! squeue -h -j $array,$merge | grep -q ." || { say "jobs still queued"; exit 1; }
say "jobs done in $(($(date +%s) - t0)) s"
if [[ ! -s $BASE/out/merged.csv ]]; then
    say "no merged CSV; job logs:"; tail -n 5 "$BASE"/out/*.out; exit 1
fi
"$BIN" run "$SWEEP" --backend cpu --out "$BASE/out/single.csv" 2>/dev/null
cmp "$BASE/out/merged.csv" "$BASE/out/single.csv"
say "merged CSV of $TASKS shards is byte-identical to one run ($(wc -l < "$BASE/out/single.csv") lines)"
stop
trap - EXIT
rm -rf "$BASE"
