#!/usr/bin/env bash
# Exercise the SLURM profile (workflow/profiles/slurm) for real, on a one-node SLURM cluster
# on this machine: Debian's slurm-wlm and munge, one node `localhost`, one partition `debug`,
# no accounting database. Then run config/quick.yaml through the SLURM executor from a
# clean clone of the repository and check that the jobs went through sbatch.
#
#   .ci/slurm_localhost.sh [REPO_DIR] [EXTRA SNAKEMAKE ARGS...]
#
# REPO_DIR defaults to the repository holding this script. The clone gets the committed
# state of REPO_DIR (HEAD), except workflow/profiles/slurm, taken from REPO_DIR's working
# copy when it has uncommitted edits (PROFILE_FROM_WORKTREE=0: not), and CLONE_PATCH (a
# patch file, if set) applied over it. Needs root (apt-get, daemons)
# on Debian 12 without systemd; the daemons are started by hand and stopped on exit (set
# KEEP_SLURM=1 to leave them running). The Python environment is $VENV (default
# REPO_DIR/.venv, with the project installed); snakemake-executor-plugin-slurm is added to
# it when missing. State, logs and the clone go under $WORK (default: a fresh /tmp dir).
set -euo pipefail

HERE="$(cd "$(dirname "$0")/.." && pwd)"
REPO="${1:-$HERE}"
[ $# -gt 0 ] && shift
REPO="$(cd "$REPO" && pwd)"
VENV="${VENV:-$REPO/.venv}"
WORK="${WORK:-$(mktemp -d /tmp/gspknn-slurm.XXXXXX)}"
STATE="$WORK/slurm"            # slurm.conf, spool and state dirs, daemon logs
CLONE="$WORK/gspknn"           # the clean clone the workflow runs in
mkdir -p "$STATE"/{slurmctld,slurmd,log}
echo "== work dir: $WORK"

# --- the PIDs of the daemons this script starts; only those are stopped on exit ---
STARTED_PIDS=()
SQUEUE_WATCH_PID=""
cleanup() {
    local rc=$?
    [ -n "$SQUEUE_WATCH_PID" ] && kill "$SQUEUE_WATCH_PID" 2>/dev/null || true
    if [ "${KEEP_SLURM:-0}" = 1 ]; then
        echo "== KEEP_SLURM=1: leaving running: ${STARTED_PIDS[*]:-none} (SLURM_CONF=$STATE/slurm.conf)"
    else
        # reverse order: slurmd, slurmctld, munged
        for ((i = ${#STARTED_PIDS[@]} - 1; i >= 0; i--)); do
            pid="${STARTED_PIDS[i]}"
            if kill -0 "$pid" 2>/dev/null; then
                echo "== stopping pid $pid ($(ps -o comm= -p "$pid" || true))"
                kill "$pid" 2>/dev/null || true
                for _ in $(seq 1 20); do kill -0 "$pid" 2>/dev/null || break; sleep 0.5; done
                kill -0 "$pid" 2>/dev/null && kill -9 "$pid" 2>/dev/null || true
            fi
        done
    fi
    if [ "${KEEP_SLURM:-0}" != 1 ] && [ "$(readlink /etc/slurm/slurm.conf 2>/dev/null)" = "$STATE/slurm.conf" ]; then
        rm -f /etc/slurm/slurm.conf
    fi
    echo "== exit status $rc"
    exit "$rc"
}
trap cleanup EXIT

# --- 1. packages ------------------------------------------------------------------------
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
    echo "== apt-get install slurm-wlm munge"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q
    apt-get install -y -q --no-install-recommends slurm-wlm munge
fi
echo "== slurm-wlm $(dpkg-query -W -f='${Version}' slurm-wlm 2>/dev/null || echo '?')," \
    "munge $(dpkg-query -W -f='${Version}' munge 2>/dev/null || echo '?')"

# --- 2. munge: a key if absent, then munged (unless one already answers) -----------------
if [ ! -s /etc/munge/munge.key ]; then
    echo "== creating /etc/munge/munge.key"
    mkdir -p /etc/munge
    if command -v mungekey >/dev/null; then
        mungekey --create --keyfile=/etc/munge/munge.key
    else
        dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key status=none
    fi
    chown munge:munge /etc/munge/munge.key
    chmod 0400 /etc/munge/munge.key
fi
if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    echo "== munged already running: using it (not stopped at exit)"
else
    mkdir -p /run/munge /var/log/munge /var/lib/munge
    chown munge:munge /run/munge /var/log/munge /var/lib/munge
    chmod 0755 /run/munge
    # munged daemonises itself and writes its PID file; run it as the munge user
    runuser -u munge -- /usr/sbin/munged
    for _ in $(seq 1 20); do [ -s /run/munge/munged.pid ] && break; sleep 0.5; done
    STARTED_PIDS+=("$(cat /run/munge/munged.pid)")
    munge -n | unmunge >/dev/null
    echo "== munged started, pid ${STARTED_PIDS[-1]}"
fi

# --- 3. slurm.conf: one node, one partition, no accounting, no cgroups -------------------
# The node's topology as slurmd sees it (CPUs, sockets, cores, threads), so that
# CR_Core_Memory hands out the real cores; memory from `free -m` minus a margin.
TOPO="$(slurmd -C | head -1 | tr ' ' '\n' | grep -E '^(CPUs|Boards|SocketsPerBoard|CoresPerSocket|ThreadsPerCore)=' | tr '\n' ' ')"
MEM_TOTAL="$(free -m | awk '/^Mem:/ {print $2}')"
MEM_MARGIN="${MEM_MARGIN:-1024}"
REAL_MEM=$((MEM_TOTAL - MEM_MARGIN))
export SLURM_CONF="$STATE/slurm.conf"   # clients (sbatch, squeue, sinfo) and daemons read it
cat >"$SLURM_CONF" <<EOF
# Written by .ci/slurm_localhost.sh: a one-node cluster on this machine.
ClusterName=localhost
SlurmctldHost=localhost
SlurmUser=root
AuthType=auth/munge
MpiDefault=none
# No cgroups: plain /proc process tracking and no task binding.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
ReturnToService=2
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
StateSaveLocation=$STATE/slurmctld
SlurmdSpoolDir=$STATE/slurmd
SlurmctldLogFile=$STATE/log/slurmctld.log
SlurmdLogFile=$STATE/log/slurmd.log
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
# No accounting database: sacct has nothing to ask, so the job states come from squeue,
# which keeps finished jobs for MinJobAge seconds (long enough for the plugin's checks).
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MinJobAge=3600
InactiveLimit=0
KillWait=30
Waittime=0
NodeName=localhost NodeAddr=127.0.0.1 $TOPO RealMemory=$REAL_MEM State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
echo "== $SLURM_CONF:"; grep -E '^(NodeName|PartitionName)' "$SLURM_CONF"
# SLURM_CONF alone is not enough: inside a job, snakemake-executor-plugin-slurm-jobstep
# drops SLURM_* variables (SLURM_CONF too) before its nested srun, which then looks for
# /etc/slurm/slurm.conf. So that path links to ours (and only ever to one of ours).
ETC_CONF=/etc/slurm/slurm.conf
if [ -e "$ETC_CONF" ] && ! grep -q '^# Written by .ci/slurm_localhost.sh' "$ETC_CONF"; then
    echo "!! $ETC_CONF exists and is not ours; refusing to replace it" >&2
    exit 1
fi
mkdir -p /etc/slurm
ln -sfn "$SLURM_CONF" "$ETC_CONF"

# --- 4. slurmctld and slurmd in the foreground (-D), in the background of this shell ------
if pgrep -x slurmctld >/dev/null || pgrep -x slurmd >/dev/null; then
    echo "!! a slurmctld or slurmd is already running on this machine; refusing to start another" >&2
    exit 1
fi
slurmctld -D -i -f "$SLURM_CONF" >"$STATE/log/slurmctld.out" 2>&1 &
STARTED_PIDS+=("$!"); echo "== slurmctld started, pid $!"
slurmd -D -N localhost -f "$SLURM_CONF" >"$STATE/log/slurmd.out" 2>&1 &
STARTED_PIDS+=("$!"); echo "== slurmd started, pid $!"

echo "== waiting for the node to be idle"
for i in $(seq 1 60); do
    state="$(sinfo -h -n localhost -o %T 2>/dev/null || true)"
    [ "$state" = idle ] && break
    if [ "$i" = 60 ]; then
        echo "!! node not idle after 120 s (state: '${state:-none}')" >&2
        tail -20 "$STATE"/log/*.log "$STATE"/log/*.out >&2 || true
        exit 1
    fi
    sleep 2
done
sinfo
# a trivial job first, to check that sbatch/srun work at all
srun -p debug -N1 -n1 --mem=10 -t 1 hostname

# --- 5. the workflow from a clean clone, through the SLURM executor ----------------------
# shellcheck disable=SC1091
. "$VENV/bin/activate"
python -c 'import snakemake_executor_plugin_slurm' 2>/dev/null \
    || pip install -q "snakemake-executor-plugin-slurm>=1.0"
echo "== snakemake $(snakemake --version)," \
    "snakemake-executor-plugin-slurm $(pip show snakemake-executor-plugin-slurm 2>/dev/null | awk '/^Version:/ {print $2}')," \
    "snakemake-executor-plugin-slurm-jobstep $(pip show snakemake-executor-plugin-slurm-jobstep 2>/dev/null | awk '/^Version:/ {print $2}')"

git clone -q "$REPO" "$CLONE"
cd "$CLONE"
echo "== clone of $(git -C "$CLONE" log -1 --format='%h %s')"
# The profile under test is REPO_DIR's working copy: if it has uncommitted edits, they go
# over the clone (PROFILE_FROM_WORKTREE=0 runs the committed profile as it is).
if [ "${PROFILE_FROM_WORKTREE:-1}" = 1 ] \
    && ! git -C "$REPO" diff --quiet HEAD -- workflow/profiles/slurm; then
    echo "== using the working copy of workflow/profiles/slurm (uncommitted edits):"
    cp -a "$REPO/workflow/profiles/slurm/." workflow/profiles/slurm/
    git --no-pager diff -- workflow/profiles/slurm | sed 's/^/   /'
fi

# CLONE_PATCH: a patch file (git diff) applied to the clone, to try a fix not yet committed
if [ -n "${CLONE_PATCH:-}" ]; then
    echo "== applying $CLONE_PATCH to the clone:"
    git apply --stat "$CLONE_PATCH" | sed 's/^/   /'
    git apply "$CLONE_PATCH"
fi

# The venv's gspknn is an editable install of REPO_DIR: put the clone's package first, here
# and in the jobs (sbatch passes the environment on).
export PYTHONPATH="$CLONE${PYTHONPATH:+:$PYTHONPATH}"
python -c 'import gspknn, sys; print("== gspknn imported from", gspknn.__file__)'

# squeue every 5 s during the run: the evidence that jobs sit in SLURM's queue
(while true; do echo "--- $(date +%T)"; squeue -h -o '%i %j %T %C %m %M' 2>&1; sleep 5; done) \
    >"$WORK/squeue_watch.log" 2>&1 &
SQUEUE_WATCH_PID=$!

# Cluster specifics passed here, not in the profile:
#  (no slurm_account: the plugin tries to guess one with sacct, finds none and submits
#  without -A; its --slurm-no-account flag is accepted but unused in plugin 2.8.0)
#  --slurm-status-command squeue: sacct has no database to ask
#  --slurm-keep-successful-logs: keep the per-job SLURM logs as evidence
#  --max-threads: the node has $(nproc) CPUs; rule roundtrip asks for 5 threads, and sbatch
#      rejects a --cpus-per-task that no node has
#  --slurm-init-seconds-before-status-checks 10: a short first wait on a small cluster
SMK=(snakemake --workflow-profile workflow/profiles/slurm --configfile config/quick.yaml
    --slurm-status-command squeue --slurm-keep-successful-logs
    --slurm-init-seconds-before-status-checks 10 --max-threads "$(nproc)" "$@")
echo "== ${SMK[*]}"
t0=$(date +%s)
set +e
"${SMK[@]}" 2>&1 | tee "$WORK/snakemake.log"
smk_rc=${PIPESTATUS[0]}
set -e
t1=$(date +%s)
kill "$SQUEUE_WATCH_PID" 2>/dev/null || true; SQUEUE_WATCH_PID=""
echo "== snakemake exit status $smk_rc, wall time $((t1 - t0)) s"

# --- 6. evidence -------------------------------------------------------------------------
# (a grep that matches nothing must not end the script here)
set +o pipefail
echo "== squeue during the run: snapshots with jobs, the largest queue seen"
grep -v -- '^---' "$WORK/squeue_watch.log" | awk '{print $1}' | sort -u | wc -l \
    | xargs echo "   distinct SLURM job ids seen by the squeue watch:"
awk '/^---/ {if (n > m) m = n; n = 0; next} {n++} END {if (n > m) m = n; print "   most jobs in one snapshot:", m+0}' \
    "$WORK/squeue_watch.log"
grep -m1 -B1 -A6 -E ' (RUNNING|PENDING) ' "$WORK/squeue_watch.log" | sed 's/^/   /' || true
echo "== all jobs slurmctld still knows (finished ones stay for MinJobAge=3600 s):"
# (without the srun test job above, named hostname)
squeue --states=all -h -o '%i|%j|%T|%C|%m|%M' | grep -v '|hostname|' | sort -n >"$WORK/squeue_all.txt"
sed 's/^/   /' "$WORK/squeue_all.txt" | head -5; echo "   ..."
n_jobs=$(wc -l <"$WORK/squeue_all.txt")
n_done=$(grep -c '|COMPLETED|' "$WORK/squeue_all.txt" || true)
echo "   $n_jobs jobs, $n_done COMPLETED; states: $(cut -d'|' -f3 "$WORK/squeue_all.txt" | sort | uniq -c | tr -s ' ' | tr '\n' ',')"
n_submitted=$(grep -c 'has been submitted with SLURM jobid' "$WORK/snakemake.log" || true)
echo "== snakemake log: $n_submitted jobs submitted with sbatch"
n_logs=$(find .snakemake/slurm_logs -type f -name '*.log' 2>/dev/null | wc -l)
echo "== .snakemake/slurm_logs: $n_logs SLURM log files, per rule:"
find .snakemake/slurm_logs -mindepth 1 -maxdepth 1 -type d 2>/dev/null \
    | while read -r d; do printf '   %-22s %s\n' "$(basename "$d")" "$(find "$d" -type f | wc -l)"; done
first_log="$(find .snakemake/slurm_logs -type f -name '*.log' 2>/dev/null | sort | head -1)"
if [ -n "$first_log" ]; then echo "== one of them ($first_log), tail:"; tail -5 "$first_log" | sed 's/^/   /'; fi

# --- 7. the end result -------------------------------------------------------------------
fail=0
[ "$smk_rc" = 0 ] || { echo "!! snakemake failed ($smk_rc)"; fail=1; }
if [ -s results/report.md ]; then
    echo "== results/report.md exists ($(wc -l <results/report.md) lines):"; head -5 results/report.md | sed 's/^/   /'
else
    echo "!! results/report.md missing"; fail=1
fi
[ "$n_logs" -gt 0 ] || { echo "!! no SLURM log files: did anything go through sbatch?"; fail=1; }
[ "$n_submitted" -gt 0 ] || { echo "!! snakemake submitted nothing with sbatch"; fail=1; }
echo "== summary: snakemake rc=$smk_rc, wall $((t1 - t0)) s, sbatch submissions $n_submitted," \
    "SLURM log files $n_logs, SLURM jobs known $n_jobs ($n_done COMPLETED)"
exit "$fail"
