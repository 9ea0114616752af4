"""The robot side imports without the training stack, and servo stays free of the simulator.

- ``geometry``, ``scene``, ``servo``, ``sim``, ``ros2`` (and ``resources``) import none of
  torch, torchvision, albumentations, pycocotools; ``ros2`` imports ``rclpy`` only when its
  rclpy transport runs;
- ``servo`` (what a robot runs) imports neither ``scene`` nor ``sim``: a robot renders
  nothing and simulates nothing.
"""

import subprocess
import sys

TRAINING_STACK = ("torch", "torchvision", "albumentations", "pycocotools")

BLOCK_TRAINING_STACK = f"""
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {TRAINING_STACK!r}:
            raise ImportError('blocked for this test: ' + name)
        return None
sys.meta_path.insert(0, Block())
import pkgutil, importlib
import detservo.geometry, detservo.scene, detservo.servo, detservo.sim, detservo.datasets
import detservo.ros2
for pkg in (detservo.geometry, detservo.scene, detservo.servo, detservo.sim, detservo.ros2):
    for mod in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):
        importlib.import_module(mod.name)
bad = [m for m in sys.modules if m.split('.')[0] in {TRAINING_STACK!r} + ('rclpy',)]
assert not bad, bad
assert 'detservo.ros2.rclpy_node' in sys.modules
print('ok')
"""

SERVO_ALONE = """
import sys, pkgutil, importlib
import detservo.servo
for mod in pkgutil.walk_packages(detservo.servo.__path__, 'detservo.servo.'):
    importlib.import_module(mod.name)
bad = sorted(m for m in sys.modules if m.startswith(('detservo.scene', 'detservo.sim')))
assert not bad, bad
print('ok')
"""


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_robot_side_imports_without_training_stack():
    result = _run(BLOCK_TRAINING_STACK)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip().endswith("ok")


def test_servo_imports_neither_scene_nor_sim():
    result = _run(SERVO_ALONE)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip().endswith("ok")
