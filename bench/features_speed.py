"""Cost of the guided agents' features extractor per call, with and without the hand's offset (--hand-features).

    python bench/features_speed.py [--rounds 7] [--calls 200] [--torch-threads 1]

One JSON line per (env, batch): the median ms per call of ``TimeToGoFeatures`` without and with ``HandError`` over
paired rounds in rotating order (bench/timing.py's ``paired``), their ratio, torch's thread count (set explicitly)
and the 1-minute load beside them. Batch 8 is one rollout step of the 8 training envs, 256 one PPO minibatch.
Numbers depend on the machine's load; trust the ratio.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import torch  # noqa: E402

import wam_ofc_gym  # noqa: E402, F401  (registers the envs)
from bench.timing import emit, paired  # noqa: E402
from wam_ofc_gym.policies.features import TimeToGoFeatures, time_features_kwargs  # noqa: E402


def main(argv=None) -> int:
    """Time both extractors on WamReach4-v0 and WamReach7-v0 at batch 8 and 256; print one JSON line each."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=7, help="paired rounds (>= 1)")
    ap.add_argument("--calls", type=int, default=200, help="forward calls per timing (>= 1)")
    ap.add_argument("--torch-threads", type=int, default=1, help="torch.set_num_threads (>= 1)")
    a = ap.parse_args(argv)
    for name in ("rounds", "calls", "torch_threads"):
        if getattr(a, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(a, name)}")
    torch.set_num_threads(a.torch_threads)
    for env_id in ("WamReach4-v0", "WamReach7-v0"):
        env = gym.make(env_id)
        space = env.unwrapped.observation_space
        extractors = {hand: TimeToGoFeatures(space, **time_features_kwargs(env, hand=hand)["features_extractor_kwargs"])
                      for hand in (False, True)}
        for batch in (8, 256):
            x = torch.randn(batch, space.shape[0], generator=torch.Generator().manual_seed(0))

            def calls(f):
                def run():
                    with torch.no_grad():
                        for _ in range(a.calls):
                            f(x)
                return run

            med, _ = paired({"plain": calls(extractors[False]), "hand": calls(extractors[True])}, a.rounds, 1)
            emit({"bench": "features_speed", "env_id": env_id, "batch": batch,
                  "plain_ms_per_call": round(med["plain"] / a.calls, 4), "hand_ms_per_call": round(med["hand"] / a.calls, 4),
                  "ratio": round(med["hand"] / med["plain"], 2), "rounds": a.rounds, "calls": a.calls,
                  "torch_threads": torch.get_num_threads(), "loadavg_1min": round(os.getloadavg()[0], 2)})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
