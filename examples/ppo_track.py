"""Train a stable-baselines3 PPO agent on EmoSim/Track-v0 and compare it with a random and a zero policy.

    pip install -e ".[rl]"
    python examples/ppo_track.py [--steps 5000] [--emotion joy] [--behaviour walk] [--seed 0] [--base pd|balance]

The reference is the synthetic clip of the emotion retargeted to the humanoid
(emosim.envs.default_reference, cached). With --base balance the action is a torque
residual on top of the balance controller, so the zero policy is the controller
alone. Prints the mean episode return and length of the random, zero and trained
policies over the same seeds.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import emosim.envs  # noqa: F401  (registers EmoSim/*)
from emosim.envs import default_reference


def evaluate(env: gym.Env, policy, episodes: int, seed: int) -> tuple[float, float]:
    returns, lengths = [], []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, steps, done = 0.0, 0, False
        while not done:
            action = policy(obs)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            steps += 1
            done = terminated or truncated
        returns.append(total)
        lengths.append(steps)
    return float(np.mean(returns)), float(np.mean(lengths))


def main() -> None:
    from stable_baselines3 import PPO

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--emotion", default="joy")
    parser.add_argument("--behaviour", default="walk")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--base", choices=("pd", "balance"), default="pd")
    args = parser.parse_args()

    reference = default_reference(args.emotion, args.behaviour)
    make = lambda: gym.make("EmoSim/Track-v0", reference=reference, emotion=args.emotion, max_episode_steps=300,  # noqa: E731
                            base=args.base)
    env = make()
    env.action_space.seed(args.seed)
    random_return, random_len = evaluate(env, lambda obs: env.action_space.sample(), args.episodes, 1000)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    zero_return, zero_len = evaluate(env, lambda obs: zero, args.episodes, 1000)

    model = PPO("MlpPolicy", make(), seed=args.seed, n_steps=512, batch_size=128, verbose=0, device="cpu")
    start = time.time()
    model.learn(total_timesteps=args.steps)
    seconds = time.time() - start
    trained_return, trained_len = evaluate(env, lambda obs: model.predict(obs, deterministic=True)[0], args.episodes, 1000)

    print(f"EmoSim/Track-v0 base={args.base}, {args.emotion} {args.behaviour}, PPO {args.steps} steps in {seconds:.0f} s")
    print(f"{'policy':<10}{'mean return':>14}{'mean length':>14}")
    print(f"{'random':<10}{random_return:>14.2f}{random_len:>14.1f}")
    print(f"{'zero':<10}{zero_return:>14.2f}{zero_len:>14.1f}")
    print(f"{'PPO':<10}{trained_return:>14.2f}{trained_len:>14.1f}")


if __name__ == "__main__":
    main()
