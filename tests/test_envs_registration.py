# SPDX-License-Identifier: Apache-2.0
"""Registration of the SPHere/* ids without `import sphere_envs`: the startup hook (envs/_sphere_envs_gym.py, run by
sphere_envs_gym.pth in site-packages) registers them when gymnasium is imported, and leaves interpreter start light.

These tests need the project installed (`pip install -e .` or `pip install .`): the hook is a copy in site-packages.
"""

import re
import subprocess
import sys
import warnings

import gymnasium as gym

NOT_INSTALLED = "the startup hook did not run: install the project (python -m pip install -e .)"
HEAVY = ("gymnasium", "numpy", "warp", "newton", "sphere_envs", "sphere_newton")


def run_fresh(code, *flags):
    """Run ``code`` in a fresh interpreter (site-packages and its .pth files processed as usual)."""
    out = subprocess.run([sys.executable, *flags, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "environments were not registered" not in out.stderr, out.stderr[-2000:]  # the hook's warning
    return out


def test_task_names_are_the_tasks():
    from sphere_envs._registry import TASK_NAMES
    from sphere_envs.tasks import TASKS

    assert tuple(TASKS) == TASK_NAMES


def test_spec_without_importing_sphere_envs():
    code = f"""
import sys
assert "_sphere_envs_gym" in sys.modules, {NOT_INSTALLED!r}
assert not [m for m in {HEAVY!r} if m in sys.modules], sys.modules.keys()
import gymnasium as gym
assert "sphere_envs" not in sys.modules and "warp" not in sys.modules and "newton" not in sys.modules
spec = gym.spec("SPHere/ClothCatch-v0")
assert spec.entry_point == "sphere_envs.env:SPHereEnv", spec.entry_point
assert spec.vector_entry_point == "sphere_envs.env:SPHereVectorEnv", spec.vector_entry_point
assert spec.kwargs == {{"task": "ClothCatch"}}, spec.kwargs
print(sorted(i for i in gym.registry if i.startswith("SPHere/")))
assert "sphere_envs" not in sys.modules and "warp" not in sys.modules
hook = sys.modules["_sphere_envs_gym"]
assert hook._Finder not in sys.meta_path, sys.meta_path  # off sys.meta_path once gymnasium is in
assert not isinstance(gym.__spec__.loader, hook._Loader) and gym.__loader__ is gym.__spec__.loader
"""
    out = run_fresh(code)
    assert "['SPHere/ClothCatch-v0', 'SPHere/ClothTransport-v0', 'SPHere/Pour-v0']" in out.stdout


def test_startup_stays_light():
    code = f"""
import sys, types
assert "_sphere_envs_gym" in sys.modules, {NOT_INSTALLED!r}
hook = sys.modules["_sphere_envs_gym"]
print(sorted(v.__name__ for v in vars(hook).values() if isinstance(v, types.ModuleType)))
print([m for m in {HEAVY!r} + ("importlib.metadata", "sphere_envs._registry") if m in sys.modules])
print(hook._Finder in sys.meta_path and sys.meta_path.index(hook._Finder))
"""
    out = run_fresh(code, "-X", "importtime")
    imported, heavy, position = out.stdout.splitlines()
    assert imported == "['os', 'sys']"  # loaded by site.py anyway
    assert heavy == "[]"
    assert position == "0"  # in front of the path finders, so it sees gymnasium's import
    # -X importtime: "import time: self [us] | cumulative | name"; a few hundred us here, generous bound
    times = [int(m.group(1)) for m in re.finditer(r"import time:\s+\d+ \|\s+(\d+) \|\s+_sphere_envs_gym$",
                                                  out.stderr, re.M)]
    assert times and times[0] < 50_000, out.stderr[-2000:]


def test_registers_at_once_when_gymnasium_is_already_imported():
    code = f"""
import sys
import gymnasium as gym
assert "_sphere_envs_gym" in sys.modules, {NOT_INSTALLED!r}
ids = [i for i in gym.registry if i.startswith("SPHere/")]
assert len(ids) == 3, ids
for i in ids:
    del gym.registry[i]
del sys.modules["sphere_envs._registry"]
import _sphere_envs_gym
_sphere_envs_gym.install()
assert sorted(i for i in gym.registry if i.startswith("SPHere/")) == ids
assert "sphere_envs" not in sys.modules and _sphere_envs_gym._Finder not in sys.meta_path
"""
    run_fresh(code)


def test_import_sphere_envs_reuses_the_registration():
    import _sphere_envs_gym

    import sphere_envs

    assert sphere_envs._registry is sys.modules["sphere_envs._registry"]
    assert sphere_envs.register_envs is sphere_envs._registry.register_envs
    assert sphere_envs.NAMESPACE == "SPHere" and tuple(sphere_envs.TASKS) == sphere_envs.TASK_NAMES
    specs = {i: s for i, s in gym.registry.items() if i.startswith("SPHere/")}
    assert sorted(specs) == ["SPHere/ClothCatch-v0", "SPHere/ClothTransport-v0", "SPHere/Pour-v0"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # gymnasium warns when an id is registered twice
        sphere_envs.register_envs()
        _sphere_envs_gym.register()
    assert all(gym.registry[i] is s for i, s in specs.items())
