# Sourced by tests/slurm/run.sh: a one-node Slurm cluster on this machine, started as root and
# stopped again by slurm_stop whatever happened. No systemd and no cgroup plugin is needed:
# ProctrackType=proctrack/linuxproc, TaskPlugin=task/none, no accounting daemon (job ends go
# to a jobcomp/filetxt log).

# slurm_start DIR: configuration, state and logs in DIR; exports SLURM_CONF.
slurm_start() {
    SLURM_DIR=$1
    mkdir -p "$SLURM_DIR"/{state,spool,log}
    local node cpus
    node=$(hostname -s)
    cpus=$(nproc)
    cat > "$SLURM_DIR/slurm.conf" <<CONF
ClusterName=gyroscan-ci
SlurmctldHost=$node(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$SLURM_DIR/state
SlurmdSpoolDir=$SLURM_DIR/spool
SlurmctldPidFile=$SLURM_DIR/slurmctld.pid
SlurmdPidFile=$SLURM_DIR/slurmd.pid
SlurmctldLogFile=$SLURM_DIR/log/slurmctld.log
SlurmdLogFile=$SLURM_DIR/log/slurmd.log
SlurmctldPort=6817
SlurmdPort=6818
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$SLURM_DIR/log/jobcomp.log
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
MpiDefault=none
ReturnToService=2
KillWait=30
MinJobAge=3600
SlurmctldTimeout=30
SlurmdTimeout=30
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=ci Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF
    export SLURM_CONF=$SLURM_DIR/slurm.conf
    # munge: the key the package made (or a new one), the daemon as its own user.
    if [ ! -s /etc/munge/munge.key ]; then
        mungekey --create --force
        chown munge:munge /etc/munge/munge.key
    fi
    mkdir -p /run/munge /var/log/munge /var/lib/munge
    chown munge:munge /run/munge /var/log/munge /var/lib/munge
    if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
        runuser -u munge -- /usr/sbin/munged
        MUNGED_STARTED=1
    fi
    slurmctld
    slurmd
    # Up when the node is idle (a node that came back after a crash may say down: resume it).
    local t
    for t in $(seq 1 60); do
        case $(sinfo -h -N -o %t 2>/dev/null | head -1) in
            idle) return 0 ;;
            down*|drain*) scontrol update nodename="$node" state=resume 2>/dev/null || true ;;
        esac
        sleep 1
    done
    echo "slurm: the node is not idle after 60 s: $(sinfo -N 2>&1)" >&2
    tail -20 "$SLURM_DIR"/log/*.log >&2
    return 1
}

# slurm_stop: cancel every job, stop the daemons this started (and munged if it started it).
slurm_stop() {
    [ -n "${SLURM_DIR:-}" ] || return 0
    scancel --quiet --user root 2>/dev/null || true
    local pidfile pid
    for pidfile in "$SLURM_DIR/slurmd.pid" "$SLURM_DIR/slurmctld.pid"; do
        if [ -s "$pidfile" ]; then
            pid=$(cat "$pidfile")
            kill "$pid" 2>/dev/null || true
            for _ in $(seq 1 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
            kill -9 "$pid" 2>/dev/null || true
        fi
    done
    pkill -x slurmstepd 2>/dev/null || true
    if [ "${MUNGED_STARTED:-0}" = 1 ]; then
        pkill -x munged 2>/dev/null || true
    fi
    SLURM_DIR=
}

# job_field JOB KEY: KEY's value in `scontrol show job JOB` (the first task's for an array).
job_field() {
    scontrol show job "$1" 2>/dev/null | tr ' ' '\n' | sed -n "s/^$2=//p" | head -1
}

# wait_done JOB SECONDS: until every task of JOB has ended (no longer pending or running).
wait_done() {
    local t
    for t in $(seq 1 "$2"); do
        if [ -z "$(squeue -h -j "$1" -o %i 2>/dev/null)" ]; then
            return 0
        fi
        sleep 1
    done
    echo "slurm: job $1 not done after $2 s:" >&2
    squeue -j "$1" >&2 || true
    return 1
}
