#!/usr/bin/env python3
"""What the Slurm executor costs a large database: a discrete-event simulation of the driver (docs/slurm.md).

The DAG is the sample's (configs/sample.yaml, `closecap plan --json`) scaled up: per session field_calibration,
camera_intrinsics, world_alignment; per object scan_fusion, poisson_mesh; per take tracker_import, skeleton_ik,
template_alignment (which also reads the previous take's: a chain per session), object_motion, export. Node run
times are the sample's (seconds on one CPU, measured). The cluster has CPUS slots; a task starts SCHED_LATENCY
after it is submitted (or when a slot frees), runs JOB_OVERHEAD + its nodes' time, and the driver sees it end at
its next poll. The driver's policy is the executor's: submit as producers finish, one sbatch per stage and round
(job arrays of at most 1000 tasks), at most MAX_JOBS tasks queued or running; `--group-seconds S` packs ready nodes
of a stage into one task until their expected time reaches S (run-node runs them one after the other).

  scripts/slurm_scale_sim.py                      # 500 sessions, 25,000 takes, the policies side by side
  scripts/slurm_scale_sim.py --sessions 3 --takes 3 --cpus 2 --sched-latency 0.7   # about the sample on this box
"""
import argparse
import collections
import heapq
import itertools

# Seconds per node on one CPU (the sample's local run; skeleton_ik is 2 s for a hands-only rig, 45 s full body).
STAGE_SECONDS = {
    "field_calibration": 0.3, "camera_intrinsics": 8.0, "world_alignment": 0.1,
    "scan_fusion": 14.0, "poisson_mesh": 20.0,
    "tracker_import": 0.06, "skeleton_ik": 24.0, "template_alignment": 1.8, "object_motion": 0.03, "export": 0.15,
}


def build_dag(sessions, takes, objects):
    nodes, deps = [], []  # nodes[i] = stage; deps[i] = producer indices

    def add(stage, d):
        nodes.append(stage)
        deps.append(d)
        return len(nodes) - 1

    for s in range(sessions):
        fc = add("field_calibration", [])
        ci = add("camera_intrinsics", []) if s % 3 == 2 else None
        cam = [ci] if ci is not None else []
        wa = add("world_alignment", [fc] + cam)
        meshes, fusions = [], []
        for _ in range(objects):
            sf = add("scan_fusion", cam)
            fusions.append(sf)
            meshes.append(add("poisson_mesh", [sf]))
        prev = None
        for _ in range(takes):
            ti = add("tracker_import", [])
            sk = add("skeleton_ik", [fc, ti, wa])
            ta = add("template_alignment", [fc, ti, wa] + cam + fusions + ([prev] if prev is not None else []))
            prev = ta
            om = add("object_motion", [fc, ti, wa, ta])
            add("export", [om, sk] + meshes)
    return nodes, deps


def simulate(nodes, deps, cpus, sched_latency, job_overhead, poll, max_jobs, arrays, group_seconds):
    n = len(nodes)
    dependents = [[] for _ in range(n)]
    remaining = [len(d) for d in deps]
    for i, d in enumerate(deps):
        for p in d:
            dependents[p].append(i)
    ready = [i for i in range(n) if remaining[i] == 0]
    queued = {}                     # stage -> nodes waiting for submission
    free_slots = cpus
    pending = []                    # (eligible time, seq, task) waiting for a slot
    running = []                    # heap of (end time, seq, task)
    seen_done = []                  # nodes ended, seen at the next poll
    outstanding_end = []            # tasks ended
    seq = itertools.count()
    t = 0.0
    stats = dict(sbatch=0, tasks=0, peak_outstanding=0, squeue=0, overhead_cpu_s=0.0)
    outstanding = 0
    done = 0
    busy = 0.0
    while done < n:
        # The driver's round at time t: ready nodes join their stage's queue; each stage with queued nodes gets
        # one sbatch (an array of up to 1000 tasks) while there is room under max_jobs.
        for i in ready:
            queued.setdefault(nodes[i], collections.deque()).append(i)
        ready = []
        for stage, q in queued.items():
            if not q or outstanding >= max_jobs:
                continue
            per_task = 1
            if group_seconds > 0:
                per_task = max(1, int(group_seconds // max(STAGE_SECONDS[stage], 1e-3)))
            submitted = 0
            while q and outstanding < max_jobs:
                tk = [q.popleft() for _ in range(min(per_task, len(q)))]
                outstanding += 1
                submitted += 1
                stats["tasks"] += 1
                heapq.heappush(pending, (t + sched_latency, next(seq), tk))
            stats["sbatch"] += (submitted + 999) // 1000 if arrays else submitted
        stats["peak_outstanding"] = max(stats["peak_outstanding"], outstanding)
        t_round = t
        # The cluster until the next poll.
        t_next = t + poll
        while True:
            progressed = False
            while free_slots > 0 and pending and pending[0][0] <= t_next:
                start, _, tk = heapq.heappop(pending)
                free_slots -= 1
                stats["overhead_cpu_s"] += job_overhead
                # The task's nodes run one after the other; each one's result is seen on its own.
                end = max(start, t) + job_overhead
                for i in tk:
                    end += STAGE_SECONDS[nodes[i]]
                    heapq.heappush(running, (end, next(seq), "node", i))
                heapq.heappush(running, (end, next(seq), "slot", None))
                progressed = True
            if running and running[0][0] <= t_next:
                end, _, kind, i = heapq.heappop(running)
                if kind == "slot":
                    free_slots += 1
                    outstanding_end.append(1)
                else:
                    seen_done.append(i)
                progressed = True
            if not progressed:
                break
        t = t_next
        outstanding -= len(outstanding_end)
        outstanding_end = []
        for i in seen_done:
            done += 1
            for d in dependents[i]:
                remaining[d] -= 1
                if remaining[d] == 0:
                    ready.append(d)
        seen_done = []
        if not running and not pending and not ready and not any(queued.values()) and done < n:
            raise RuntimeError("stuck")
        # Jump over idle stretches (nothing can change before the next job start or end).
        nxt = [running[0][0]] if running else []
        nxt += [pending[0][0]] if pending and free_slots else []
        if not ready and not any(queued.values()) and nxt and min(nxt) > t + poll:
            t = poll * int(min(nxt) / poll)
        if outstanding:
            busy += t - t_round  # the driver asks squeue once a second while it has jobs out
    stats["makespan_s"] = t
    stats["squeue"] = int(busy)
    return stats


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sessions", type=int, default=500)
    ap.add_argument("--takes", type=int, default=50, help="per session")
    ap.add_argument("--objects", type=int, default=2, help="per session")
    ap.add_argument("--cpus", type=int, default=512)
    ap.add_argument("--sched-latency", type=float, default=5.0, help="s from sbatch (or a free slot) to start")
    ap.add_argument("--job-overhead", type=float, default=1.0,
                    help="s per task: launch, closecap start (0.5 s measured), config, DAG, completion")
    ap.add_argument("--poll", type=float, default=0.2)
    ap.add_argument("--max-jobs", type=int, default=500)
    a = ap.parse_args()
    nodes, deps = build_dag(a.sessions, a.takes, a.objects)
    work = sum(STAGE_SECONDS[s] for s in nodes)
    print(f"{a.sessions} sessions, {a.sessions * a.takes} takes: {len(nodes)} nodes, {work / 3600:.1f} CPU-hours of "
          f"work; {a.cpus} CPUs, scheduler latency {a.sched_latency} s, job overhead {a.job_overhead} s, "
          f"max-jobs {a.max_jobs}")
    print(f"{'policy':44s} {'sbatch':>8s} {'tasks':>8s} {'peak q':>7s} {'squeue':>7s} {'overhead':>11s} {'makespan':>11s}")
    for name, arrays, group, cap in [
        ("one sbatch per node (Snakemake-style)", False, 0, a.max_jobs),
        ("arrays per stage and round (default)", True, 0, a.max_jobs),
        ("arrays, --max-jobs 5000", True, 0, 5000),
        ("arrays, small nodes grouped to >= 60 s", True, 60, a.max_jobs),
        ("arrays, grouped, --max-jobs 5000", True, 60, 5000),
    ]:
        s = simulate(nodes, deps, a.cpus, a.sched_latency, a.job_overhead, a.poll, cap, arrays, group)
        print(f"{name:44s} {s['sbatch']:8d} {s['tasks']:8d} {s['peak_outstanding']:7d} {s['squeue']:7d} "
              f"{s['overhead_cpu_s'] / 60:7.1f} min {s['makespan_s'] / 60:7.1f} min")


if __name__ == "__main__":
    main()
