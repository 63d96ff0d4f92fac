#!/usr/bin/env python3
"""Counts what the batched π^n MPC solver's compaction does with a batch's iteration counts.

Input: the per-env iteration counts of one solve, one per line in env order, as written by
`WARM_PROBE_DUMP=<file> warm_probe …` (mpc/examples/warm_probe.rs). For each compaction
threshold (`PiMpcSettings::compact_below`) it replays the solver's schedule — round 1 runs the
blocks of LANES consecutive envs until at most `compact_below` of a block's envs still run (and
at least one has stopped), later rounds re-pack the running envs in order into full blocks, a
round with a single block runs to the end — and prints the block-iterations (what the solve
pays for its iterations), the block setups (each loads and factors its block's problems) and
the rounds, against the ideal packing (env-iterations / LANES).

Usage: scripts/compaction_sim.py ITERATIONS_FILE [THRESHOLDS, default all of 1..LANES-1] [LANES]
(LANES: envs per block, default 16 = `mpcrl_mpc::LANES`)
"""

import sys

DEFAULT_LANES = 16


def replay(iterations, compact_below, lanes):
    pending = [(need, 0) for need in iterations]  # (iterations needed, iterations done)
    block_iterations = 0
    setups = 0
    rounds = 0
    while pending:
        rounds += 1
        blocks = (len(pending) + lanes - 1) // lanes
        exit_at = compact_below if blocks > 1 else 0
        still = []
        for b in range(blocks):
            chunk = pending[b * lanes:(b + 1) * lanes]
            setups += 1
            left = sorted(need - done for need, done in chunk)
            # run until at most `exit_at` lanes are left (and at least one lane stopped)
            keep = min(exit_at, len(chunk) - 1)
            ran = left[len(chunk) - 1 - keep]
            block_iterations += ran
            still.extend((need, done + ran) for need, done in chunk if need - done > ran)
        pending = still
    return block_iterations, setups, rounds


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    path = sys.argv[1]
    try:
        with open(path, encoding="utf-8") as f:
            iterations = [int(line) for line in f if line.strip()]
    except (OSError, ValueError) as e:
        sys.exit(f"{path}: expected one non-negative integer per line ({e})")
    if not iterations or min(iterations) < 0:
        sys.exit(f"{path}: expected one non-negative integer per line, at least one line")
    try:
        lanes = int(sys.argv[3]) if len(sys.argv) > 3 else DEFAULT_LANES
    except ValueError:
        sys.exit(f"lanes {sys.argv[3]!r}: expected an integer >= 2")
    if lanes < 2:
        sys.exit(f"lanes {lanes}: expected an integer >= 2")
    spec = sys.argv[2] if len(sys.argv) > 2 else ",".join(str(t) for t in range(1, lanes))
    try:
        thresholds = [int(t) for t in spec.split(",")]
    except ValueError:
        sys.exit(f"thresholds {spec!r}: expected comma-separated integers in 1..={lanes - 1}")
    for t in thresholds:
        if not 1 <= t < lanes:
            sys.exit(f"threshold {t}: expected 1..={lanes - 1}")
    ideal = max(sum(iterations), 1) / lanes
    print(f"{len(iterations)} envs, {sum(iterations)} env-iterations, ideal packing {ideal:.0f} block-iterations")
    print(f"{'compact_below':>13} {'block-iterations':>16} {'vs ideal':>8} {'setups':>6} {'rounds':>6}")
    for t in thresholds:
        bi, setups, rounds = replay(iterations, t, lanes)
        print(f"{t:>13} {bi:>16} {bi / ideal:>8.3f} {setups:>6} {rounds:>6}")
    blocks = [max(iterations[i:i + lanes]) for i in range(0, len(iterations), lanes)]
    print(f"{'off':>13} {sum(blocks):>16} {sum(blocks) / ideal:>8.3f} {len(blocks):>6} {1:>6}")


if __name__ == "__main__":
    main()
