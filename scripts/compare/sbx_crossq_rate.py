"""sbx CrossQ gradient steps per second, [512, 512, 256] actor and critics, batch 256,
obs 27, actions 5 (what `robocraft bench learner` measures)."""
import sys, time
import numpy as np
import gymnasium as gym
from sbx import CrossQ

class Dummy(gym.Env):
    observation_space = gym.spaces.Box(-1, 1, (27,), np.float32)
    action_space = gym.spaces.Box(-1, 1, (5,), np.float32)
    def reset(self, seed=None, options=None):
        return self.observation_space.sample(), {}
    def step(self, a):
        return self.observation_space.sample(), 0.0, False, False, {}

seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
env = Dummy()
model = CrossQ("MlpPolicy", env, batch_size=256, learning_starts=0, buffer_size=20000,
               policy_kwargs=dict(net_arch=dict(pi=[512, 512, 256], qf=[512, 512, 256])), seed=0, verbose=0)
model.learn(total_timesteps=300)  # fills the buffer, compiles
rb = model.replay_buffer
for _ in range(5000):
    o = np.random.uniform(-1, 1, (1, 27)).astype(np.float32)
    a = np.random.uniform(-1, 1, (1, 5)).astype(np.float32)
    rb.add(o, o, a, np.zeros(1, np.float32), np.zeros(1, np.float32), [{}])
for fused in (1, 256):
    model.train(gradient_steps=fused, batch_size=256)  # compile this size
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        model.train(gradient_steps=fused, batch_size=256)
        n += fused
    dt = time.perf_counter() - t0
    print(f"sbx CrossQ: {n / dt:.1f} updates/s ({fused} per call, {n} updates in {dt:.1f} s)")
