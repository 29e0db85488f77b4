"""Steps per second of robo/Blockworld-v0 and of the vectorized Q-learner, side by side in one run.

    python benchmarks/gym_env.py [--steps N]

Reports, for a one-block world: the bare env, the env made by gymnasium.make
(with its checker, order and time-limit wrappers), for both dynamics, and
Q-learning with 1, 16 and 192 learners side by side (learner-steps/s,
including the exact evaluations of the learning curve).
"""
import argparse
import time

import gymnasium
import numpy as np

import robo  # noqa: F401  (registers robo/Blockworld-v0)
from robo.beyond.learning import QLearningSettings, learn
from robo.blockworld.gym_env import BlockworldEnv
from robo.blockworld.simulator import World

WORLD = World(((3, 3),))


def env_rate(env, steps: int) -> float:
    actions = np.random.default_rng(0).integers(0, 3, steps).tolist()
    env.reset(seed=0)
    start = time.perf_counter()
    for a in actions:
        if env.step(a)[3]:
            env.reset()
    return steps / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=50_000)
    steps = parser.parse_args().steps
    for dynamics in ("realization", "pose"):
        bare = env_rate(BlockworldEnv(WORLD, dynamics=dynamics), steps)
        made = env_rate(gymnasium.make("robo/Blockworld-v0", world=WORLD.blocks, dynamics=dynamics), steps)
        print(f"env {dynamics:12s} bare {bare:9.0f} steps/s   gymnasium.make {made:9.0f} steps/s")
    settings = QLearningSettings(steps=steps // 5)
    for learners in (1, 16, 192):
        worlds = [WORLD] * max(1, learners // 16) if learners > 1 else [WORLD]
        seeds = list(range(learners // len(worlds)))
        start = time.perf_counter()
        learn(worlds, seeds, settings)
        rate = len(worlds) * len(seeds) * settings.steps / (time.perf_counter() - start)
        print(f"Q-learning {learners:4d} learners side by side: {rate:10.0f} learner-steps/s")


if __name__ == "__main__":
    main()
