#!/usr/bin/env bash
# A single-node Slurm cluster on this machine, for `robocraft grid --backend
# slurm` and tests/grid_slurm.rs: installs munge, slurmctld, slurmd and the
# Slurm client from the distribution's packages where missing (as root,
# through apt-get), writes a minimal slurm.conf (one node, `localhost`, with
# $SLURM_CPUS CPUs, 2 by default, one partition `debug`), starts munged,
# slurmctld and slurmd without systemd, and waits until the node is idle.
#
# Idempotent: daemons that answer are left alone; a config it wrote before is
# rewritten only when it would change. It exits 0 with the cluster up, 2 with
# a message naming what is missing when it cannot install or start (not root,
# no apt-get, no network), so a caller can skip.
set -uo pipefail

CPUS="${SLURM_CPUS:-2}"
CONF_DIR=/etc/slurm
CONF="$CONF_DIR/slurm.conf"
MARK="# written by robocraft scripts/setup-slurm.sh"

say() { echo "setup-slurm: $*" >&2; }
cannot() { say "cannot set up Slurm: $*"; exit 2; }

if sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
    say "a Slurm cluster already answers (sinfo: $(sinfo -h -o '%N %T %c' | head -1))"
    exit 0
fi

need=()
command -v munged >/dev/null 2>&1 || need+=(munge)
command -v slurmctld >/dev/null 2>&1 || need+=(slurmctld)
command -v slurmd >/dev/null 2>&1 || need+=(slurmd)
command -v sbatch >/dev/null 2>&1 || need+=(slurm-client)
if [ "${#need[@]}" -gt 0 ]; then
    [ "$(id -u)" = 0 ] || cannot "missing ${need[*]} and not root (run: sudo $0)"
    command -v apt-get >/dev/null 2>&1 || cannot "missing ${need[*]} and no apt-get to install them"
    say "installing ${need[*]} (apt-get)"
    export DEBIAN_FRONTEND=noninteractive
    if ! apt-get install -y --no-install-recommends "${need[@]}" >/tmp/setup-slurm-apt.log 2>&1; then
        apt-get update >>/tmp/setup-slurm-apt.log 2>&1 || true
        apt-get install -y --no-install-recommends "${need[@]}" >>/tmp/setup-slurm-apt.log 2>&1 ||
            cannot "apt-get install ${need[*]} failed (log: /tmp/setup-slurm-apt.log)"
    fi
fi
[ "$(id -u)" = 0 ] || cannot "starting the daemons needs root (run: sudo $0)"

# munge: a key (the package's postinst makes one; make it if not) and the daemon.
mkdir -p /etc/munge /run/munge /var/lib/munge /var/log/munge
if [ ! -s /etc/munge/munge.key ]; then
    if command -v mungekey >/dev/null 2>&1; then mungekey --create --force >/dev/null 2>&1 || true; fi
    [ -s /etc/munge/munge.key ] || dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 2>/dev/null
fi
if id munge >/dev/null 2>&1; then
    chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge
fi
chmod 0700 /etc/munge && chmod 0400 /etc/munge/munge.key
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    if id munge >/dev/null 2>&1; then
        runuser -u munge -- /usr/sbin/munged || cannot "munged did not start"
    else
        /usr/sbin/munged --force || cannot "munged did not start"
    fi
    sleep 1
fi
munge -n | unmunge >/dev/null 2>&1 || cannot "munge does not answer"

# slurm.conf: one node, localhost, $CPUS CPUs, the memory this machine has.
MEM=$(awk '/MemTotal/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)
mkdir -p "$CONF_DIR" /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/slurm
NEW=$(cat <<CONF
$MARK
ClusterName=robocraft
SlurmctldHost=localhost
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
ReturnToService=2
SlurmdParameters=config_overrides
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurm/slurmctld.pid
SlurmdPidFile=/run/slurm/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
MaxArraySize=10001
MinJobAge=300
KillWait=5
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
)
if [ -f "$CONF" ] && ! grep -qF "$MARK" "$CONF"; then
    cannot "$CONF exists and was not written by this script; leaving it alone"
fi
if [ "$(cat "$CONF" 2>/dev/null)" != "$NEW" ]; then
    echo "$NEW" >"$CONF"
    say "wrote $CONF (localhost, $CPUS CPUs, ${MEM} MB)"
fi

pgrep -x slurmctld >/dev/null || slurmctld || cannot "slurmctld did not start (see /var/log/slurm/slurmctld.log)"
pgrep -x slurmd >/dev/null || slurmd -N localhost || cannot "slurmd did not start (see /var/log/slurm/slurmd.log)"

for _ in $(seq 1 30); do
    state=$(sinfo -h -n localhost -o %T 2>/dev/null | head -1)
    case "$state" in
        idle|mixed|allocated) say "cluster up: node localhost $state, $CPUS CPUs"; exit 0 ;;
        down*|drain*) scontrol update nodename=localhost state=resume >/dev/null 2>&1 || true ;;
    esac
    sleep 1
done
cannot "the node did not become idle (sinfo: $(sinfo 2>&1 | tail -2)); logs in /var/log/slurm/"
