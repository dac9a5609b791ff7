"""What ours' updates did to the held-out queries of the learning study (issue 14 item 5), from a
``benchmarks/claims.py --studies learning`` run's trial cache: no trial is simulated again.

    python benchmarks/update_effects.py --out OUT [--world paper] [--db OUT/kbs/paper_s0.sqlite ...]

For each knowledge base: ours replayed on the stream as the study did (the same rounds, through
``OUT/trials.jsonl``), then every held-out query's code as built and after the stream
(``kbgrasp.evaluation.learning.update_effects``): which kind of code it is after (a generalized
model made of stream successes only, a stream-only or mixed code in a model of collected
candidates, a rebuilt code of collected candidates), kept / gained / lost, and the yaw between
the query and the code. Prints one table per knowledge base and pooled, and writes
``OUT/update_effects_WORLD.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="the claims run's --out (its trials.jsonl and kbs/)")
    ap.add_argument("--world", choices=("paper", "field"), default="paper")
    ap.add_argument("--db", action="append", type=Path, default=[], help="knowledge bases (default OUT/kbs/WORLD_s*.sqlite)")
    ap.add_argument("--stream", type=int, default=16, help="as the study ran it (claims.py --stream)")
    ap.add_argument("--held-out", type=int, default=16)
    ap.add_argument("--field-stream", type=int, default=3, help="as the study ran it (claims.py --field-stream)")
    ap.add_argument("--field-held-out", type=int, default=3)
    ap.add_argument("--max-attempts", type=int, default=3)
    ap.add_argument("--points", type=int, default=2, help="as the study ran it (claims.py --points; --full: 3)")
    args = ap.parse_args(argv)

    from kbgrasp.evaluation.learning import effects_table, field_sets, learned_codebook, paper_sets, update_effects
    from kbgrasp.evaluation.trialcache import TrialCache
    from kbgrasp.knowledge.store import KnowledgeBase

    dbs = args.db or sorted((args.out / "kbs").glob(f"{args.world}_s*.sqlite"))
    cache = TrialCache(args.out / "trials.jsonl")
    everything, per_kb = [], {}
    for db in dbs:
        with KnowledgeBase.open(db, readonly=True) as kb:
            seed, codebook = kb.seed or 0, kb.load_built_codebook("som")[0]
        if args.world == "paper":
            stream, held = paper_sets(seed, args.stream, args.held_out)
        else:
            stream, held = field_sets(seed, args.field_stream, args.field_held_out)
        after = learned_codebook(codebook, stream, cache, None, args.max_attempts, args.points)
        effects = update_effects(codebook, after, held, cache)
        per_kb[db.stem] = {"codes": [codebook.n_codes, after.n_codes], "effects": effects}
        everything += effects
        print(f"\n{db.name}: {codebook.n_codes} -> {after.n_codes} codes after the stream\n{effects_table(effects)}")
    print(f"\npooled over {len(dbs)} knowledge bases ({len(everything)} held-out queries):\n{effects_table(everything)}")
    print(f"\ntrials simulated now: {cache.stats.executed} (0 when the study's cache holds every trial)")
    (args.out / f"update_effects_{args.world}.json").write_text(json.dumps(per_kb, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
