"""Without Stable-Baselines3 (CI installs no torch): ``uavsim.env.training`` still imports, its plugin registers no
policy, and ``train_ppo`` stops with one line naming the extra, before anything is written."""

from __future__ import annotations

import subprocess
import sys
import textwrap


def test_without_the_library_train_ppo_names_the_extra_and_writes_nothing(tmp_path):
    code = textwrap.dedent(f"""
        import sys
        sys.modules["stable_baselines3"] = None  # as if not installed
        sys.modules["torch"] = None
        from uavsim.env import training
        assert training.uavsim_policies() == []
        try:
            training.train_ppo(None, seed=1, timesteps=10, out={str(tmp_path / "out")!r}, eval_seeds=[2],
                               eval_every=10)
        except ImportError as exc:
            print(exc)
    """)
    env = {"PATH": "/usr/bin:/bin", "UAVSIM_PPO_MODEL": ""}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("train_ppo needs ") and "(not installed): pip install" in r.stdout
    assert "uavsim-spectrum[sb3]" in r.stdout
    assert not (tmp_path / "out").exists()
